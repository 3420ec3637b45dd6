"""``POST /validate``: the planner's independent validator, over HTTP."""

from __future__ import annotations

from fastapi import APIRouter

from schemas.common import ErrorDetail
from schemas.mapping import check_problem
from schemas.validate import ValidateRequest, ValidateResponse
from service import worker
from service.deps import PoolDep, SettingsDep
from service.errors import ApiError, invalid
from service.pool import WorkerTimeout
from service.routers.plan import ERRORS, run_job

router = APIRouter(tags=["validate"])


@router.post("/validate", response_model=ValidateResponse, responses=ERRORS)
async def validate(body: ValidateRequest, settings: SettingsDep, pool: PoolDep) -> ValidateResponse:
    """Check a joint plan: starts, goals, moves, obstacles, vertex/swap/stay-at-goal
    conflicts, and the claimed cost vectors when given. A bad plan is a 200 with
    ``valid: false``; a bad *problem* is a 422."""
    issues = check_problem(body.problem, settings.limits)
    for i, p in enumerate(body.paths):
        if len(p) > settings.max_path:
            issues.append(
                ErrorDetail(
                    field=f"body.paths.{i}",
                    reason=f"path has {len(p)} steps; this server accepts at most"
                    f" {settings.max_path}",
                )
            )
    if len(body.paths) > settings.max_robots:
        issues.append(
            ErrorDetail(
                field="body.paths",
                reason=f"{len(body.paths)} paths; this server accepts at most"
                f" {settings.max_robots}",
            )
        )
    if issues:
        raise invalid(issues)
    try:
        found = await run_job(
            pool,
            settings,
            worker.validate,
            body.problem,
            [[tuple(c) for c in p] for p in body.paths],
            body.costs,
            timeout=settings.max_time_limit + settings.grace_seconds,
        )
    except WorkerTimeout:
        raise ApiError(
            503, "overloaded", "validation took too long", headers={"Retry-After": "1"}
        ) from None
    return ValidateResponse.model_validate({"valid": not found, "violations": found})
