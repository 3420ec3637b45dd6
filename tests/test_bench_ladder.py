"""bench/lcbs_movingai.py's ladder: it runs from a clone, tells crashes from timeouts, and
compares with CBSH2-RTC's table as documented (issue #18, issue #14)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from bench.lcbs_movingai import Reference, Run, execute, ladder_overall, ladder_rows

ROOT = Path(__file__).resolve().parents[1]


def test_missing_shared_data_is_one_line_and_a_non_zero_exit(tmp_path):
    env = {**os.environ, "MRCUSSP_SHARED": str(tmp_path / "nowhere")}
    r = subprocess.run(
        [sys.executable, "-m", "bench.lcbs_movingai", "--ladder"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "not found" in lines[0] and "nowhere" in lines[0]


def test_a_crashing_child_is_a_crash_with_its_first_error_line_not_a_timeout():
    out = execute(Run("no-such-map", 3, 1, 1, 5.0))
    assert out["status"] == "crashed" and not out["valid"]
    assert out["error"].startswith("InvalidProblem: map file not found")
    assert "\n" not in out["error"]


def _res(m, k, i, valid, seconds, total):
    status = "optimal" if valid else "timeout"
    return dict(
        map=m, robots=k, instance=i, valid=valid, seconds=seconds, total=total, status=status
    )


def test_ladder_rows_compare_on_instances_both_solved_and_flag_wrong_costs():
    refs = {
        ("m", 1, 10): Reference("m", 1, 10, True, 0.5, 100),
        ("m", 2, 10): Reference("m", 2, 10, True, 1.0, 200),
        ("m", 3, 10): Reference("m", 3, 10, False, None, None),
        ("m", 4, 10): Reference("m", 4, 10, True, 4.0, 300),
    }
    results = [
        _res("m", 10, 1, True, 2.0, [100]),
        _res("m", 10, 2, True, 6.0, [201]),  # wrong sum of costs
        _res("m", 10, 3, True, 9.0, [50]),  # only LCBS solved it: not compared
        _res("m", 10, 4, False, 20.0, []),  # only CBSH2-RTC solved it
        {**_res("m", 20, 1, False, 0.1, []), "status": "crashed", "error": "Boom: x"},
    ]
    rows = {r["k"]: r for r in ladder_rows(results, refs)}
    r = rows[10]
    assert (r["lcbs_solved"], r["cbsh2rtc_solved"], r["both"]) == (3, 3, 2)
    assert r["lcbs_median_both_s"] == 4.0 and r["cbsh2rtc_median_both_s"] == 0.75
    assert r["ratio_of_medians"] == 4.0 / 0.75
    assert r["cbsh2rtc_only"] == [4]
    assert r["soc_mismatches"] == [{"instance": 2, "lcbs": [201], "cbsh2rtc": 200}]
    crashed = rows[20]
    assert crashed["crashed"] == [{"instance": 1, "error": "Boom: x"}]
    assert crashed["cbsh2rtc_solved"] is None  # no reference row for k = 20
    overall = ladder_overall(results, refs)
    assert overall["soc_mismatches"] == 1 and overall["cbsh2rtc_only"] == 1
    assert overall["lcbs_only"] == 1 and overall["median_of_ratios"] == (2.0 / 0.5 + 6.0) / 2
    assert overall["median_of_cpu_ratios"] is None  # these results carry no CPU seconds
    results[0]["cpu_seconds"], results[1]["cpu_seconds"] = 1.0, 2.0
    assert ladder_overall(results, refs)["median_of_cpu_ratios"] == (1.0 / 0.5 + 2.0) / 2
    assert ladder_rows(results, refs)[0]["cpu_ratio_of_medians"] == 1.5 / 0.75
