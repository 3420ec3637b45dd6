"""Start and stop of the live missions inside the app's lifespan (hub, store, manager).

When the zenoh hub cannot listen (port taken, ``zenoh_listen`` empty) or reach the router
of ``zenoh_connect``, or the mission database cannot be used, the rest of the service runs
as before and ``/missions`` answers 503 naming the reason (``/readyz`` reports it too).
Start-up order: the store is checked and its unfinished missions built, the hub opens
admitting their robots, then the controllers resume. ``startup_mission`` is created once
the hub is up, unless a mission with its id is already in the store (a restarted service
resumes that one instead); a startup mission the manager rejects stops the start-up with
the reason.

The knobs of this part (:class:`MissionSettings`) are read from ``MRCUSSP_*`` environment
variables like :class:`service.settings.Settings`.
"""

from __future__ import annotations

import logging
import os
import time
from typing import TYPE_CHECKING, Literal

from fastapi import FastAPI
from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

from schemas.missions import ZenohTls
from service.pool import SolverPool
from service.settings import Settings

if TYPE_CHECKING:
    from service.missions import MissionManager

log = logging.getLogger("service.missions")


class MissionSettings(BaseSettings):
    """Trust and caps of live missions, e.g. ``MRCUSSP_MAX_MISSIONS=8``."""

    model_config = SettingsConfigDict(env_prefix="MRCUSSP_", extra="ignore")

    #: ``usrpwd``: every robot logs in with the credentials issued with its mission, under
    #: access control; ``none``: no login and no access control (loopback hubs only)
    zenoh_auth: Literal["usrpwd", "none"] = "usrpwd"
    #: file of the secret the robots' credentials derive from (default: beside the
    #: mission database; created 0600 on first use)
    zenoh_secret_file: str = ""
    #: robots' login slots in the hub's pool (each robot of a mission takes one; the hub's
    #: open time and memory grow with it: about 0.8 s and 24 MB for 1,024, 1.5 s and 54 MB
    #: for 4,096, measured on the loaded 2-core machine)
    zenoh_slots: int = Field(default=4096, ge=1, le=65_536)
    #: mutual TLS of the hub (PEM files; the listen endpoint is then ``tls/HOST:PORT``)
    zenoh_tls_ca: str = ""
    zenoh_tls_cert: str = ""
    zenoh_tls_key: str = ""
    #: the service's login on an external router (with ``MRCUSSP_ZENOH_CONNECT``)
    zenoh_user: str = ""
    zenoh_password: str = ""
    #: cap on unfinished missions in total (per token: ``MRCUSSP_MAX_MISSIONS_PER_TOKEN``
    #: of :class:`service.settings.Settings`)
    max_missions: int = Field(default=64, ge=1, le=10_000)
    #: caps on event-stream (SSE) clients, per mission and in total
    max_streams_per_mission: int = Field(default=1024, ge=1)
    max_streams: int = Field(default=4096, ge=1)


def _tls(ms: MissionSettings) -> ZenohTls | None:

    files = (ms.zenoh_tls_ca, ms.zenoh_tls_cert, ms.zenoh_tls_key)
    if not any(files):
        return None
    if not all(files):
        raise ValueError("MRCUSSP_ZENOH_TLS_CA, _CERT and _KEY go together")
    return ZenohTls(ca=files[0], cert=files[1], key=files[2])


async def open_missions(app: FastAPI, settings: Settings, pool: SolverPool) -> None:
    from service.mission_store import MissionStore
    from service.missions import Caps, MissionConfig, MissionManager, StreamLimits
    from service.missions.credentials import Keyring
    from service.zenoh_hub import Hub, endpoint_host

    app.state.missions = None
    app.state.hub = None
    app.state.missions_problems = []
    connect = settings.zenoh_connect_endpoints
    if not settings.zenoh_listen and not connect:
        app.state.missions_error = (
            "no zenoh hub configured (MRCUSSP_ZENOH_LISTEN or MRCUSSP_ZENOH_CONNECT)"
        )
        return
    try:
        ms = MissionSettings()
        tls = _tls(ms)
        for e in connect or [settings.zenoh_listen]:
            host = endpoint_host(e)
        if (
            ms.zenoh_auth == "none"
            and not connect
            and host not in ("127.0.0.1", "localhost", "[::1]")
        ):
            raise ValueError(
                f"MRCUSSP_ZENOH_AUTH=none is refused on {settings.zenoh_listen}: loopback only"
            )
        authenticate = ms.zenoh_auth == "usrpwd" and not connect
        keyring = None
        if authenticate:
            secret = ms.zenoh_secret_file or os.path.join(
                os.path.dirname(os.path.abspath(settings.missions_db)), "zenoh-secret"
            )
            try:
                keyring = Keyring.from_file(secret, slots=ms.zenoh_slots)
            except OSError as exc:
                raise ValueError(f"cannot read or create the secret {secret}: {exc}") from None
    except (ValueError, OSError) as exc:
        app.state.missions_error = f"zenoh hub misconfigured: {exc}"
        log.error(app.state.missions_error)
        return
    login = (ms.zenoh_user, ms.zenoh_password) if ms.zenoh_user else None
    hub = Hub(
        settings.zenoh_listen,
        connect,
        settings.zenoh_connect_timeout,
        authenticate=authenticate,
        tls=tls,
        login=login,
        keyring=keyring,  # the same pool as the manager's: the hub's dictionary is its logins
    )
    store = MissionStore(settings.missions_db)
    config = MissionConfig(
        time_limit=settings.mission_time_limit,
        grace=settings.grace_seconds,
        start_timeout=settings.mission_start_timeout,
        sense_timeout=settings.mission_sense_timeout,
    )
    mgr = MissionManager(
        pool,
        dict(app.state.domains.domains),
        hub,
        store,
        config,
        keyring=keyring,
        caps=Caps(ms.max_missions, settings.max_missions_per_token),
        streams=StreamLimits(ms.max_streams_per_mission, ms.max_streams),
    )
    t0 = time.perf_counter()
    try:
        await mgr.load()
    except Exception as exc:  # the stateless endpoints stay up whatever the file holds
        log.exception("mission database unusable")
        app.state.missions_error = f"mission database {settings.missions_db} unusable: {exc}"
        await store.close()
        return
    app.state.missions_problems = store.problems  # (quarantines on demand show too)
    log.info(
        "missions loaded",
        extra={"unfinished": len(mgr.missions), "seconds": round(time.perf_counter() - t0, 3)},
    )
    try:
        await hub.open(mgr.on_message, mgr.admitted())
    except Exception as exc:
        where = f"connect to {', '.join(connect)}" if connect else f"listen on {hub.listen}"
        app.state.missions_error = f"zenoh hub cannot {where}: {exc}"
        log.error(app.state.missions_error)
        await hub.close()
        await store.close()
        return
    app.state.hub = hub
    try:
        mgr.launch_all()
        await _create_startup_mission(mgr, settings)
    except Exception:
        await mgr.close()
        await hub.close()
        raise
    app.state.missions = mgr


async def _create_startup_mission(mgr: MissionManager, settings: Settings) -> None:
    from service.missions import MissionError

    req = settings.startup_mission
    if req is None:
        return
    if req.id is not None and await mgr.info(req.id) is not None:
        log.info("startup mission exists", extra={"mission": req.id})
        return
    try:
        await mgr.create(req)
    except MissionError as exc:
        msg = f"MRCUSSP_STARTUP_MISSION {req.id!r}: {exc}"
        log.error(msg)
        raise RuntimeError(msg) from None
    log.info("startup mission created", extra={"mission": req.id, "domain": req.domain})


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
