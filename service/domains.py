"""The built-in domains, loaded once at start-up (off the event loop) and cached as
inline problems for ``/plan``."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

from schemas.mapping import domain_problem
from schemas.problem import ProblemSpec

log = logging.getLogger("service.domains")


@dataclass
class DomainStore:
    domains: dict[str, Any] = field(default_factory=dict)  #: name -> planner Domain
    problems: dict[str, ProblemSpec] = field(default_factory=dict)
    error: str | None = None  #: why the built-ins could not be loaded, if they could not

    @classmethod
    def load(cls) -> DomainStore:
        """Blocking: read every built-in domain file (call through ``asyncio.to_thread``)."""
        store = cls()
        try:
            from planner.builtin import builtin_names, load_builtin
        except ImportError as exc:  # the planner ships no built-in domains
            store.error = f"built-in domains unavailable: {exc}"
            log.warning(store.error)
            return store
        for name in builtin_names():
            try:
                dom = load_builtin(name)
            except Exception as exc:  # a broken data file must not stop the service
                log.error("cannot load built-in domain", extra={"domain": name, "error": str(exc)})
                continue
            store.domains[name] = dom
            store.problems[name] = domain_problem(dom)
        return store

    def names(self) -> list[str]:
        return list(self.domains)
