"""mmctl bench's tiled formations (issue 10): the graphs reach every follower, the
tiling is R-1..R-7 repeated, and the bench's figures are consistent with each other."""
from __future__ import annotations

import numpy as np
import pytest

from mmctl.errors import ParameterError
from mmctl.multiagent.graph import CommGraph
from mmctl.sim.bench import GRAPHS, bench, graph_edges, tiled_scenario
from mmctl.sim.scenario import load_scenario


@pytest.mark.parametrize("kind", GRAPHS)
@pytest.mark.parametrize("n", [1, 2, 3, 7, 64, 129])
def test_every_bench_graph_reaches_every_follower(kind, n):
    edges, pinned = graph_edges(n, kind)
    g = CommGraph.from_edges(n, [(a - 1, b - 1) for a, b in edges], pinned=[p - 1 for p in pinned])
    # reachability from the leader, by breadth-first search over the edges (independent
    # of CommGraph's own check)
    seen, frontier = {p - 1 for p in pinned}, [p - 1 for p in pinned]
    while frontier:
        nxt = [b - 1 for a, b in edges if a - 1 in frontier and b - 1 not in seen]
        seen |= set(nxt)
        frontier = nxt
    assert seen == set(range(n)) and g.n == n


def test_tiled_scenario_repeats_the_table2_arms_and_rejects_bad_sizes():
    s = tiled_scenario(load_scenario("paper"), 16, "ring")
    assert s.formation.arms == tuple(f"R-{1 + i % 7}" for i in range(16))
    assert s.name == "paper-x16-ring"
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ParameterError, match="--arms"):
            tiled_scenario(load_scenario("paper"), bad)
    with pytest.raises(ParameterError, match="--graph"):
        graph_edges(4, "star")


def test_bench_figures_are_consistent():
    r = bench(tiled_scenario(load_scenario("paper"), 3), duration=0.05)
    assert r["arms"] == 3 and r["steps"] == 50 and r["status"] == "ok"
    assert r["ratio"] == pytest.approx(r["engine_wall_s"] / r["floor_wall_s"])
    assert r["us_per_arm_step"] == pytest.approx(1e6 * r["engine_wall_s"] / 50 / 3)
    assert np.isfinite(r["ratio_cpu"]) and r["peak_rss_mb"] > 0


def test_bench_on_a_mujoco_plant_reports_its_ratio_to_the_engine(capsys):
    """mmctl bench --plant mujoco: the same run on MuJoCo after the engine's, both ok,
    the ratio is the quotient of the two loops' wall times (and CPU times)."""
    pytest.importorskip("mujoco")
    import json

    from mmctl.cli import main
    assert main(["bench", "--plant", "mujoco", "--duration", "0.2", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["status"] == "ok" and r["plant_status"] == "ok"
    assert r["plant"] == {"engine": "mujoco", "dynamics": "rigid"}
    assert r["mujoco_over_engine"] == pytest.approx(r["plant_wall_s"] / r["engine_wall_s"])
    assert r["mujoco_over_engine_cpu"] == pytest.approx(r["plant_cpu_s"] / r["engine_cpu_s"])
    assert r["us_per_step_plant"] == pytest.approx(1e6 * r["plant_wall_s"] / r["steps"])
    assert r["steps"] == 200 and r["plant_wall_s"] > 0


@pytest.mark.parametrize("argv, expect", [
    (["--plant", "mujoco:soft"], "rigid or urdf"),
    (["--plant", "bullet"], "expected pinocchio, mujoco or drake"),
])
def test_bench_bad_plant_is_one_line(argv, expect, capsys):
    from mmctl.cli import main
    with pytest.raises(SystemExit) as exc:           # argparse's usage error
        main(["bench", *argv])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert expect in err and "Traceback" not in err, err
