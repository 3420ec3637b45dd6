"""``GET /domains`` and ``GET /domains/{name}``: the built-in domains."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Query

from schemas.common import ErrorResponse
from schemas.domain import DomainDetail, DomainSummary
from schemas.mapping import domain_detail, domain_summary
from service.deps import DomainsDep
from service.errors import ApiError

router = APIRouter(tags=["domains"])


@router.get("/domains", response_model=list[DomainSummary])
async def list_domains(store: DomainsDep) -> list[DomainSummary]:
    """Every built-in domain, with its objectives, contexts and robot count."""
    return [domain_summary(d) for d in store.domains.values()]


@router.get(
    "/domains/{name}",
    response_model=DomainDetail,
    responses={404: {"model": ErrorResponse, "description": "no such built-in domain"}},
)
async def get_domain(
    store: DomainsDep,
    name: Annotated[str, Path(max_length=64)],
    layers: Annotated[bool, Query(description="include every cost layer")] = False,
) -> DomainDetail:
    """One built-in domain: grid, objectives, contexts, prior, landmarks, robots."""
    dom = store.domains.get(name)
    if dom is None:
        raise ApiError(
            404, "not_found", f"no built-in domain {name!r}; have {', '.join(store.names())}"
        )
    return domain_detail(dom, layers)
