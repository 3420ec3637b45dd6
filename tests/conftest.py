from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

settings.register_profile("ci", deadline=None, derandomize=True, print_blob=True)
settings.register_profile("dev", deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture()
def room_cost_files(tmp_path: Path) -> str:
    """Two 32x32 layers for room-32-32-4 (ones; stripes of ones every 4th row), as the
    comma-separated ``--costs`` argument of ``mrcussp plan``."""
    ones = " ".join(["1"] * 32)
    zeros = " ".join(["0"] * 32)
    (tmp_path / "time.cost").write_text("\n".join([ones] * 32))
    (tmp_path / "stripes.cost").write_text(
        "\n".join(ones if y % 4 == 0 else zeros for y in range(32))
    )
    return f"{tmp_path / 'time.cost'},{tmp_path / 'stripes.cost'}"
