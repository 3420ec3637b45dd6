"""Fixtures of the service tests (helpers live in ``helpers_service``)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from helpers_service import InProcess, Server, in_process, make_settings, uvicorn_server


@pytest.fixture(scope="module")
def api() -> Iterator[InProcess]:
    with in_process(make_settings()) as c:
        yield c


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    with uvicorn_server(tmp_path_factory.mktemp("uvicorn")) as s:
        yield s
