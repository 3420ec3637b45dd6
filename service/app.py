"""The FastAPI application: ``create_app(settings)``; served by ``mrcussp serve``."""

from __future__ import annotations

import asyncio
import functools
import logging
import os
import time
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI
from pydantic.json_schema import models_json_schema

from service import errors
from service.auth import TokenTable
from service.deps import RAW_BODIES
from service.domains import DomainStore
from service.foxglove_live import open_foxglove
from service.metrics import Registry
from service.middleware import RequestContext
from service.mission_settings import close_missions, open_missions
from service.pool import SolverPool
from service.routers import dashboard, domains, health, infer, missions, plan, validate
from service.security_gate import Guard
from service.security_routes import router as auth_router
from service.settings import Settings, private_dir

log = logging.getLogger("service.app")


def create_app(settings: Settings | None = None, tokens: TokenTable | None = None) -> FastAPI:
    """The app. ``tokens`` defaults to ``settings.tokens_file`` (none: every protected
    route answers 401 until a token is configured; ``mrcussp serve`` generates one)."""
    settings = settings or Settings()
    if tokens is None:
        tokens = TokenTable.load(settings.tokens_file) if settings.tokens_file else TokenTable()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        pool: SolverPool
        if settings.solver == "local":
            pool = SolverPool(settings.workers, settings.queue_limit)
        else:  # Ray tasks (docs/scaling.md); ray is imported only then
            from service.ray_pool import RayPool

            pool = RayPool(settings.workers, settings.queue_limit, address=settings.ray_address)
        app.state.pool = pool
        app.state.metrics.watch_pool(pool)
        t0 = time.perf_counter()
        if os.path.dirname(os.path.abspath(settings.missions_db)) == os.path.abspath(
            settings.state_dir
        ):
            await asyncio.to_thread(private_dir, settings.state_dir)
        try:
            app.state.domains, _ = await asyncio.gather(
                asyncio.to_thread(DomainStore.load), pool.start()
            )
            log.info(
                "service ready",
                extra={
                    "workers": settings.workers,
                    "solver": settings.solver,
                    "warmup_s": round(time.perf_counter() - t0, 3),
                },
            )
            await open_missions(app, settings, pool)
            app.state.foxglove = await open_foxglove(app)  # None unless settings.foxglove
            yield
        finally:
            log.info("shutting down", extra={"busy": pool.busy})
            if getattr(app.state, "foxglove", None) is not None:
                await app.state.foxglove.close()
            await close_missions(app)
            await pool.close(settings.shutdown_grace)
            parser = getattr(app.state, "parser", None)
            if parser is not None:
                parser.shutdown(wait=False, cancel_futures=True)
            log.info("stopped")

    app = FastAPI(
        title="mrcussp planning service",
        version="1",
        description="Lexicographic multi-robot planning (LCBS) over HTTP. Every error body is"
        " an ErrorResponse naming the field and the reason.",
        lifespan=lifespan,
        # Swagger UI and ReDoc load their assets from a CDN: off unless asked for
        docs_url="/docs" if settings.docs else None,
        redoc_url=None,
    )
    app.state.settings = settings
    app.state.metrics = Registry()
    app.state.started = time.monotonic()
    errors.install(app)
    app.state.domains = DomainStore()
    app.state.guard = guard = Guard.build(settings, tokens)
    for r in (
        auth_router,
        plan.router,
        validate.router,
        infer.router,
        domains.router,
        health.router,
        missions.router,
        dashboard.router,
    ):
        app.include_router(r)
    app.add_middleware(
        RequestContext,
        metrics=app.state.metrics,
        max_body_bytes=settings.max_body_bytes,
        guard=guard,
        body_timeout=settings.body_timeout,
    )
    app.openapi = functools.partial(_openapi, app)  # type: ignore[method-assign]
    return app


def _openapi(app: FastAPI) -> dict[str, Any]:
    """FastAPI's schema plus the bodies the heavy routes parse themselves (``RAW_BODIES``)."""
    if app.openapi_schema is None:
        schema = FastAPI.openapi(app)
        _, defs = models_json_schema(
            [(m, "validation") for m in RAW_BODIES.values()],
            ref_template="#/components/schemas/{model}",
        )
        comps = schema.setdefault("components", {}).setdefault("schemas", {})
        for name, d in defs.get("$defs", {}).items():
            comps.setdefault(name, d)
        app.openapi_schema = schema
    return app.openapi_schema
