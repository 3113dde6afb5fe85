"""The full-horizon comparative study (slow: `python -m pytest -m slow`)."""
from __future__ import annotations

import json
import math

import pytest

from mmctl import study as K
from mmctl.analysis.paper_tables import TABLE5


@pytest.mark.slow
def test_full_study_paper_reading(tmp_path):
    res = K.run_comparison("paper", duration=None, out_dir=tmp_path, workers=2, literal=True,
                           progress=False)
    runs = res["readings"]["paper"]["runs"]
    # on the defended reading every strategy finishes the 350 s
    for s in ("agitsmc", "case1", "case2", "case3", "actor_critic", "identifier_actor_critic"):
        assert runs[s]["status"] == "ok", (s, runs[s]["status"])
    rows = res["table"]
    assert {r["strategy"] for r in rows} == {"AGITSMC", "Case 1", "Case 2", "Case 3"}
    for r in rows:
        assert r["ok"] and r["ours"] is not None
        for metric, vals in r["ours"].items():
            assert len(vals) == 2 and all(math.isfinite(v) and v > 0 for v in vals)
            assert tuple(r["paper"][metric]) == tuple(TABLE5[r["strategy"]][metric])
    claims = json.loads((tmp_path / "claims.json").read_text())
    assert {c["id"] for c in claims} >= {"max_position_error_reduction", "peak_torque_reduction",
                                         "lowest_IAE", "lowest_ITAE", "lowest_ISV",
                                         "cnnodp_faster", "cnnodp_smaller_error",
                                         "critic_only_half_cost"}
    # the literal reading stops, and says when
    lit = res["readings"]["paper-literal"]["runs"]["agitsmc"]
    assert lit["status"].startswith("t = 15.")
