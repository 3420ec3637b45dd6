"""Deadlines and expansion budgets shared by all searches of one solve."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from planner.result import StopReason


class BudgetExceeded(Exception):
    """Internal signal: a search hit its budget. Planners turn it into a ``timeout`` result."""

    def __init__(self, reason: StopReason) -> None:
        super().__init__(reason.value)
        self.reason = reason


@dataclass
class Budget:
    """A wall-clock deadline (seconds from creation) and a cap on node expansions.

    One ``Budget`` is shared by the high-level and all low-level searches of a solve; it is
    the only mutable object a search receives, and it is never shared between solves.
    """

    seconds: float | None = None
    max_expansions: int | None = None
    expansions: int = 0
    started: float = field(default_factory=time.monotonic)

    @property
    def deadline(self) -> float:
        return float("inf") if self.seconds is None else self.started + self.seconds

    def elapsed(self) -> float:
        return time.monotonic() - self.started

    def charge(self, n: int) -> None:
        """Count ``n`` expansions; raise :class:`BudgetExceeded` past either limit."""
        self.expansions += n
        if self.max_expansions is not None and self.expansions > self.max_expansions:
            raise BudgetExceeded(StopReason.EXPANSIONS)
        if self.seconds is not None and time.monotonic() > self.started + self.seconds:
            raise BudgetExceeded(StopReason.DEADLINE)

    def check(self) -> None:
        self.charge(0)
