"""Mutual TLS on the hub, for deployments off loopback (tested on ``tls/localhost``): a
test CA made with Debian's ``openssl`` signs the hub's and a robot's certificates. A
client without a certificate, or with one the CA did not sign, is refused at
``zenoh.open``; a robot with a signed certificate and its login connects and is heard.
User-password login and access control apply on top of TLS, as on ``tcp/``."""

from __future__ import annotations

import asyncio
import shutil
import subprocess
from pathlib import Path
from typing import Any

import pytest
import zenoh

from robot_agent.launch import free_port
from robot_agent.session import client_config
from schemas.missions import ZenohTls
from service.zenoh_hub import Hub
from tests.security.test_zenoh_hub_acl import Got, cred, eventually, keys, pose

pytestmark = [
    pytest.mark.timeout(60),
    pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl"),
]


def _openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, timeout=30)


def _ca(d: Path, name: str) -> None:
    _openssl(
        "req",
        "-x509",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-days",
        "2",
        "-subj",
        f"/CN={name}",
        "-keyout",
        f"{name}.key",
        "-out",
        f"{name}.pem",
        cwd=d,
    )


def _leaf(d: Path, name: str, ca: str, san: str) -> ZenohTls:
    _openssl(
        "req",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-subj",
        f"/CN={name}",
        "-keyout",
        f"{name}.key",
        "-out",
        f"{name}.csr",
        cwd=d,
    )
    (d / f"{name}.ext").write_text(f"subjectAltName={san}\n")
    _openssl(
        "x509",
        "-req",
        "-in",
        f"{name}.csr",
        "-CA",
        f"{ca}.pem",
        "-CAkey",
        f"{ca}.key",
        "-CAcreateserial",
        "-days",
        "2",
        "-extfile",
        f"{name}.ext",
        "-out",
        f"{name}.pem",
        cwd=d,
    )
    return ZenohTls(
        ca=str(d / f"{ca}.pem"), cert=str(d / f"{name}.pem"), key=str(d / f"{name}.key")
    )


def test_mutual_tls_refuses_clients_without_a_signed_certificate(tmp_path: Path) -> None:
    _ca(tmp_path, "ca")
    _ca(tmp_path, "rogue-ca")
    hub_tls = _leaf(tmp_path, "hub", "ca", "DNS:localhost,IP:127.0.0.1")
    robot_tls = _leaf(tmp_path, "robot", "ca", "DNS:robot-r0")
    rogue_tls = _leaf(tmp_path, "rogue", "rogue-ca", "DNS:rogue")
    endpoint = f"tls/localhost:{free_port()}"

    async def go() -> None:
        ring = keys()
        h = Hub(endpoint, tls=hub_tls, keyring=ring)
        got = Got()
        await h.open(got, {("m1", "r0"): cred("r0", ring=ring)})
        sessions: list[Any] = []
        try:

            def connect(tls: ZenohTls | None, login: bool = True) -> Any:
                conf = client_config(
                    endpoint, credential=cred("r0", ring=ring) if login else None, tls=tls
                )
                s = zenoh.open(conf)
                sessions.append(s)
                return s

            with pytest.raises(zenoh.ZError):  # no certificate
                await asyncio.to_thread(connect, None)
            with pytest.raises(zenoh.ZError):  # signed by another CA
                await asyncio.to_thread(connect, rogue_tls.model_copy(update={"ca": hub_tls.ca}))
            with pytest.raises(zenoh.ZError):  # a signed certificate, but no login
                await asyncio.to_thread(connect, robot_tls, False)
            s = await asyncio.to_thread(connect, robot_tls)
            s.put("mrcussp/v1/m1/robots/r0/pose", pose("r0", "m1"))
            assert await eventually(lambda: len(got.of("pose")) == 1)
        finally:
            for s in sessions:
                s.close()
            await h.close()

    asyncio.run(go())
