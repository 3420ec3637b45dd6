"""Annotated dependencies shared by the routers (override ``get_settings`` in tests).

They are ``async`` on purpose: FastAPI runs a plain ``def`` dependency in a worker thread,
which costs a thread hop per dependency per request."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from service.domains import DomainStore
from service.metrics import Registry
from service.pool import SolverPool
from service.settings import Settings


async def get_settings(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


async def get_pool(request: Request) -> SolverPool:
    pool: SolverPool = request.app.state.pool
    return pool


async def get_metrics(request: Request) -> Registry:
    metrics: Registry = request.app.state.metrics
    return metrics


async def get_domains(request: Request) -> DomainStore:
    store: DomainStore = request.app.state.domains
    return store


SettingsDep = Annotated[Settings, Depends(get_settings)]
PoolDep = Annotated[SolverPool, Depends(get_pool)]
MetricsDep = Annotated[Registry, Depends(get_metrics)]
DomainsDep = Annotated[DomainStore, Depends(get_domains)]
