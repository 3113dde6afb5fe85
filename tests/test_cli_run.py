"""`mmctl run` and `mmctl bench` end to end, through the real console entry point (a bad
--duration and two more of bench's refusals through `mmctl.cli.main`, the function the
entry point calls)."""
from __future__ import annotations

import json

import pytest
import subprocess
import sys

from mmctl.sim.scenario import builtin_path


def mmctl(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "mmctl", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=600)


def test_run_writes_a_complete_result(tmp_path):
    out = tmp_path / "r"
    p = mmctl("run", "paper", "--duration", "0.5", "--out", str(out), "--quiet")
    assert p.returncode == 0, p.stderr
    for f in ("COMPLETE", "meta.json", "metrics.json", "trajectory.npz",
              "fig05_angle_tracking.png", "fig06_tracking_errors.png", "fig07_control_inputs.png",
              "fig08_observer_errors.png", "fig09_critic_weights.png", "fig03_graph.png"):
        assert (out / f).is_file(), f
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "ok" and m["arms"] == 7 and m["dof"] == 2
    assert abs(m["duration"] - 0.5) < 1e-12
    assert all(v > 0 for v in m["per_joint"]["IAE"])


def test_run_rejects_unknown_key_with_its_name(tmp_path):
    bad = tmp_path / "my.toml"
    bad.write_text(builtin_path("paper").read_text().replace("[observer]", "[observer]\ng5 = 1.0"))
    p = mmctl("run", str(bad), "--duration", "0.1", "--out", str(tmp_path / "x"))
    assert p.returncode == 2
    assert "g5" in p.stderr and "my.toml" in p.stderr
    assert "Traceback" not in p.stderr


def test_run_rejects_bad_duration(capfd):
    # through mmctl.cli.main in this process (the entry point's exit 2 on a refused input
    # is test_run_rejects_unknown_key_with_its_name, above)
    from mmctl.cli import main
    try:
        code = main(["run", "paper", "--duration", "-3"])
    except SystemExit as exc:        # argparse's usage errors
        code = exc.code
    err = capfd.readouterr().err
    assert code == 2 and "--duration" in err, err


def test_literal_run_stops_and_says_why(tmp_path):
    out = tmp_path / "lit"
    p = mmctl("run", "paper-literal", "--duration", "16", "--out", str(out), "--quiet",
              "--no-figures")
    assert p.returncode == 1
    assert "STOPPED" in p.stderr and "arm" in p.stderr and "t = " in p.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["partial"] is True and m["status"] != "ok"


def test_bench_json_has_the_documented_keys():
    p = mmctl("bench", "--duration", "0.3", "--json", "--arms", "9", "--graph", "tree")
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout)
    for k in ("arms", "steps", "build_s", "engine_wall_s", "floor_wall_s", "ratio",
              "us_per_arm_step", "peak_rss_mb", "threads", "scenario", "realtime_factor"):
        assert k in r
    assert r["arms"] == 9 and r["threads"] == 1
    assert r["us_per_arm_step"] == pytest.approx(1e6 * r["engine_wall_s"] / r["steps"] / 9)
    assert r["steps"] == 300 and r["engine_wall_s"] > 0 and r["floor_wall_s"] > 0
    q = mmctl("bench", "--duration", "0.1", "--arms", "0")
    assert q.returncode == 2 and len(q.stderr.strip().splitlines()) == 1, q.stderr
    assert abs(r["ratio"] - r["engine_wall_s"] / r["floor_wall_s"]) < 1e-9


@pytest.mark.parametrize("bad", [["--arms", "-3"], ["--threads", "0"]])
def test_bench_refuses_other_bad_counts_in_one_line(bad, capfd):
    """The other refusals of the test above through ``mmctl.cli.main`` in this process
    (what ``python -m mmctl`` calls; ~4 s of imports less each): exit 2, one line."""
    from mmctl.cli import main
    try:
        code = main(["bench", "--duration", "0.1", *bad])
    except SystemExit as exc:        # argparse's usage errors
        code = exc.code
    err = capfd.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1, err
