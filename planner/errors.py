"""Exceptions raised by the planner library.

Searches never return ``None``: bad input raises :class:`InvalidProblem`; a search that
proves there is no plan returns a result whose status is ``infeasible``; callers that want
an exception for that use :func:`planner.result.PlanResult.raise_for_status`, which raises
:class:`NoSolution` or :class:`BudgetExhausted`.
"""

from __future__ import annotations


class PlannerError(Exception):
    """Base class of every error the planner raises."""


class InvalidProblem(PlannerError, ValueError):
    """The problem is malformed: start on an obstacle, duplicate starts, bad order, ..."""


class NoSolution(PlannerError):
    """The search proved that no plan exists."""


class BudgetExhausted(PlannerError):
    """The search stopped at its deadline or expansion budget before proving optimality."""
