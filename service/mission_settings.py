"""Start and stop of the live missions inside the app's lifespan (hub, store, manager).

When the zenoh hub cannot listen (port taken, ``zenoh_listen`` empty) the rest of the
service runs as before and ``/missions`` answers 503 naming the reason.
"""

from __future__ import annotations

import logging

from fastapi import FastAPI

from service.pool import SolverPool
from service.settings import Settings

log = logging.getLogger("service.missions")


async def open_missions(app: FastAPI, settings: Settings, pool: SolverPool) -> None:
    from service.mission_store import MissionStore
    from service.missions import MissionConfig, MissionManager
    from service.zenoh_hub import Hub

    app.state.missions = None
    app.state.hub = None
    if not settings.zenoh_listen:
        app.state.missions_error = "no zenoh hub configured (MRCUSSP_ZENOH_LISTEN)"
        return
    hub = Hub(settings.zenoh_listen)
    store = MissionStore(settings.missions_db)
    config = MissionConfig(
        time_limit=settings.mission_time_limit,
        grace=settings.grace_seconds,
        start_timeout=settings.mission_start_timeout,
        sense_timeout=settings.mission_sense_timeout,
    )
    mgr = MissionManager(pool, dict(app.state.domains.domains), hub, store, config)
    try:
        await hub.open(mgr.on_message)
    except Exception as exc:
        app.state.missions_error = f"zenoh hub cannot listen on {settings.zenoh_listen}: {exc}"
        log.error(app.state.missions_error)
        await hub.close()
        await store.close()
        return
    app.state.hub = hub
    try:
        await mgr.start()
    except Exception:
        await mgr.close()
        await hub.close()
        raise
    app.state.missions = mgr


async def close_missions(app: FastAPI) -> None:
    mgr = getattr(app.state, "missions", None)
    hub = getattr(app.state, "hub", None)
    app.state.missions = None
    try:
        if mgr is not None:
            await mgr.close()
    finally:
        if hub is not None:
            await hub.close()
