"""Campaign files: parsing, axis expansion, dotted keys, validation errors (no Dask)."""
from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest

from mmctl.campaign import CampaignError, load_campaign
from mmctl.campaign.keys import parse_key, set_key
from mmctl.campaign.spec import run_id_of
from mmctl.cli import main
from mmctl.sim.scenario import load_scenario, scenario_from_dict

#: the campaign of issue 11, verbatim
ISSUE_EXAMPLE = '''
scenario = "paper"          # built-in name or path
duration = 30.0             # every run's horizon (optional)
seed = 1
[[axis]]
kind = "grid"
key = "learner.lam"
values = [5.0, 10.0, 20.0]
[[axis]]
kind = "grid"
key = "compensation.k12"
values = [25.0, 50.0]
[[axis]]
kind = "random"             # N draws; a random axis joins the product as N rows
key = "initial.q"
distribution = "uniform"    # uniform | normal | choice
low = [1.5, 1.5]
high = [2.5, 2.5]
samples = 10
[[axis]]
kind = "faults"             # one single-fault run per arm x joint x onset x Phi
arms = "all"
joints = "all"
onsets = [100.0, 200.0]
Phi = [0.5, 0.9]
'''


def write(tmp_path: Path, text: str, name: str = "camp.toml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    return load_campaign(write(tmp_path_factory.mktemp("ex"), ISSUE_EXAMPLE))


# --------------------------------------------------------------------------- expansion
def test_issue_example_is_the_product_of_its_axes(example):
    base = load_scenario("paper")
    n_faults = base.n * 2 * 2 * 2                 # 7 arms x 2 joints x 2 onsets x 2 Phi
    assert [len(a.points) for a in example.axes] == [3, 2, 10, n_faults]
    assert len(example.runs) == 3 * 2 * 10 * n_faults == 3360
    assert example.duration == 30.0 and example.dof == 2
    assert len({r.run_id for r in example.runs}) == len(example.runs)
    combos = {(r.values["learner.lam"], r.values["compensation.k12"], r.values["initial.q#draw"],
               r.values["fault.arm"], r.values["fault.joint"], r.values["fault.onset"],
               r.values["fault.Phi"]) for r in example.runs}
    assert len(combos) == len(example.runs)        # every combination exactly once


def test_resolved_runs_are_the_scenario_with_the_values(example):
    for r in example.runs[::397]:
        s = scenario_from_dict(r.raw)
        v = r.values
        assert s.learner.params.lam == v["learner.lam"]
        assert s.compensation.k12 == v["compensation.k12"]
        assert s.initial.q == (v["initial.q[0]"], v["initial.q[1]"])
        assert len(s.faults) == 1
        f = s.faults[0]
        assert f.arms == (v["fault.arm"] - 1,) and f.joints == (v["fault.joint"] - 1,)
        assert (f.onset, f.Phi) == (v["fault.onset"], v["fault.Phi"])
        assert f.delta_bias == 0.05 and f.delta_omega == 0.8   # paper's [[faults]] template
        # everything not swept is the base scenario
        assert s.qppc == load_scenario("paper").qppc


def test_random_axis_is_reproducible_and_seeded(tmp_path, example):
    # the random axis alone, as axis 3 of its file (its stream is SeedSequence([seed, 3])):
    # the same draws as inside the full example, again and again; another seed, others
    grids = ISSUE_EXAMPLE[:ISSUE_EXAMPLE.index('kind = "random"')]
    rand = ISSUE_EXAMPLE[ISSUE_EXAMPLE.index('kind = "random"'):ISSUE_EXAMPLE.index("samples = 10")]
    alone = grids.replace("[5.0, 10.0, 20.0]", "[5.0]").replace("[25.0, 50.0]", "[25.0]") \
        + rand + "samples = 10\n"
    draws = [p.columns for p in example.axes[2].points]
    for name in ("a.toml", "b.toml"):
        again = load_campaign(write(tmp_path, alone, name))
        assert [p.columns for p in again.axes[2].points] == draws
    q = np.array([[d["initial.q[0]"], d["initial.q[1]"]] for d in draws])
    assert q.shape == (10, 2) and np.all(q >= 1.5) and np.all(q <= 2.5)
    assert len(np.unique(q[:, 0])) == 10
    assert [d["initial.q#draw"] for d in draws] == list(range(1, 11))
    other = load_campaign(write(tmp_path, alone.replace("seed = 1", "seed = 2"), "c.toml"))
    q2 = np.array([[p.columns["initial.q[0]"], p.columns["initial.q[1]"]]
                   for p in other.axes[2].points])
    assert not np.allclose(q, q2)
    assert example.summary()["seeds"] == {"campaign": 1, "axes": {"3": [1, 3]}}


def test_normal_and_choice_draws(tmp_path):
    c = load_campaign(write(tmp_path, """
        scenario = "paper"
        duration = 1.0
        seed = 7
        [[axis]]
        kind = "random"
        key = "qppc.beta0"
        distribution = "normal"
        mean = 10.0
        std = 0.5
        samples = 400
        [[axis]]
        kind = "random"
        key = "surface.kind"
        distribution = "choice"
        values = ["agitsmc", "case2"]
        samples = 3
    """))
    b = np.array([p.columns["qppc.beta0"] for p in c.axes[0].points])
    assert abs(b.mean() - 10.0) < 4 * 0.5 / np.sqrt(400) and 0.4 < b.std() < 0.6
    kinds = [p.columns["surface.kind"] for p in c.axes[1].points]
    assert set(kinds) <= {"agitsmc", "case2"} and len(c.runs) == 1200
    assert {scenario_from_dict(r.raw).surface.kind for r in c.runs[:3]} == set(kinds)


def test_fault_axis_subsets_and_template(tmp_path):
    c = load_campaign(write(tmp_path, """
        scenario = "paper"
        [[axis]]
        kind = "faults"
        arms = [2, 7]
        joints = [2]
        onsets = [5.0]
        Phi = [0.3, 0.6, 0.9]
        delta_bias = 0.0
    """))
    assert len(c.runs) == 2 * 1 * 1 * 3
    assert c.duration == 350.0                    # no duration: the scenario's
    arms = sorted({r.values["fault.arm"] for r in c.runs})
    assert arms == [2, 7]
    for r in c.runs:
        f = scenario_from_dict(r.raw).faults[0]
        assert f.delta_bias == 0.0 and f.delta_amp == 0.05 and f.joints == (1,)


def test_dotted_keys():
    raw = load_scenario("paper").raw
    import copy
    r = copy.deepcopy(raw)
    set_key(r, "surface.case1.k1", 3.5)
    set_key(r, "faults[0].Phi", 0.4)
    set_key(r, "formation.arms[1]", "R-3")
    set_key(r, "feedforward.scale", 0.5)
    s = scenario_from_dict(r)
    assert s.surface.options["alternatives"]["case1"]["k1"] == 3.5
    assert s.faults[0].Phi == 0.4 and s.formation.arms[1] == "R-3"
    assert s.feedforward.scale == 0.5
    assert raw["faults"][0]["Phi"] == 0.99       # the base is not touched
    assert parse_key("faults[0].Phi") == (("faults", 0, "Phi"), "faults")
    with pytest.raises(CampaignError, match="index 3 is out of range|out of range"):
        set_key(copy.deepcopy(raw), "faults[3].Phi", 0.5)
    with pytest.raises(CampaignError, match="not a table"):
        set_key(copy.deepcopy(raw), "learner.lam.x", 1.0)


def test_run_id_is_content_addressed(example):
    r = example.runs[5]
    assert run_id_of(r.raw, 30.0) == r.run_id
    assert run_id_of(r.raw, 31.0) != r.run_id
    import copy
    other = copy.deepcopy(r.raw)
    other["learner"]["lam"] = other["learner"]["lam"] + 1.0
    assert run_id_of(other, 30.0) != r.run_id


# --------------------------------------------------------------------------- errors
BAD = [
    ('[[axis]]\nkind = "grid"\nkey = "learner.nope"\nvalues = [1.0]\n',
     r"camp\.toml: \[\[axis\]\] #1 \(key = 'learner\.nope'\): value 1\.0 is rejected: .*unknown key 'nope'"),
    ('[[axis]]\nkind = "grid"\nkey = "learner.lam"\nvalues = [5.0]\n[[axis]]\nkind = "grid"\n'
     'key = "qppc.beta0"\nvalues = []\n',
     r"camp\.toml: \[\[axis\]\] #2 \(key = 'qppc\.beta0'\): values is empty"),
    ('[[axis]]\nkind = "grid"\nkey = "faults[0].Phi"\nvalues = [0.5, 1.5]\n',
     r"\[\[axis\]\] #1 \(key = 'faults\[0\]\.Phi'\): value 1\.5 is rejected: .*Phi.*must be a number > 0 and <= 1"),
    ('[[axis]]\nkind = "grid"\nkey = "faults[2].Phi"\nvalues = [0.5]\n',
     r"\[\[axis\]\] #1 \(key = 'faults\[2\]\.Phi'\): .*out of range"),
    ('[[axis]]\nkind = "grid"\nkey = "nosuch.x"\nvalues = [1]\n',
     r"#1 \(key = 'nosuch\.x'\): value 1 is rejected: unknown top-level key 'nosuch'"),
    ('[[axis]]\nkind = "spiral"\nkey = "learner.lam"\nvalues = [1]\n',
     r"\[\[axis\]\] #1 \(key = 'learner\.lam'\): kind must be one of grid, random, faults, got 'spiral'"),
    ('[[axis]]\nkind = "random"\nkey = "initial.q"\nlow = [1, 1]\nhigh = [2]\nsamples = 3\n',
     r"#1 \(key = 'initial\.q'\): low and high must have the same shape"),
    ('[[axis]]\nkind = "faults"\narms = [8]\nonsets = [1.0]\nPhi = [0.5]\n',
     r"\[\[axis\]\] #1 \(kind = 'faults'\)|#1: arms: arm 8 does not exist"),
    ('[[axis]]\nkind = "faults"\narms = "all"\nonsets = []\nPhi = [0.5]\n',
     r"#1: onsets is empty"),
    ('colour = "red"\n', r"camp\.toml: unknown top-level key 'colour'"),
    ('duration = -1.0\n', r"camp\.toml: duration must be a number of seconds > 0, got -1\.0"),
    ('scenario = "nope"\n', r"camp\.toml: scenario = 'nope': unknown scenario 'nope'"),
    ('[[axis]]\nkind = "grid"\nkey = "learner.lam"\nvalues = [5.0]\nvalue = 3\n',
     r"#1 \(key = 'learner\.lam'\): unknown key 'value' for kind = 'grid'"),
]


@pytest.mark.parametrize("text,pattern", BAD, ids=range(1, len(BAD) + 1))
def test_bad_campaigns_give_one_line(tmp_path, text, pattern):
    p = write(tmp_path, 'scenario = "paper"\nduration = 1.0\n' + text
              if not text.startswith(("scenario", "duration")) else text)
    with pytest.raises(CampaignError) as exc:
        load_campaign(p)
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith(str(p)), msg
    import re
    assert re.search(pattern, msg), msg


def test_combination_rejected_names_the_run(tmp_path):
    # each value is fine alone on the base (beta_inf = 0.5, beta0 = 10); together
    # beta0 = 2 with beta_inf = 3 breaks beta_inf < beta0 (run 4 of the product)
    p = write(tmp_path, """
        scenario = "paper"
        duration = 1.0
        [[axis]]
        kind = "grid"
        key = "qppc.beta0"
        values = [10.0, 2.0]
        [[axis]]
        kind = "grid"
        key = "qppc.beta_inf"
        values = [0.5, 3.0]
    """)
    with pytest.raises(CampaignError) as exc:
        load_campaign(p)
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith(f"{p}: run 4 (qppc.beta0 = 2.0, qppc.beta_inf = 3.0)"), msg
    import re
    assert re.search(r"beta_inf.*must be < beta0", msg), msg


def test_cli_bad_campaign_exit_2_one_line(tmp_path, capsys):
    p = write(tmp_path, 'scenario = "paper"\n[[axis]]\nkind = "grid"\nkey = "compensation.k12"\n'
                        'values = [50.0, -1.0]\n')
    out = tmp_path / "out"
    assert main(["sweep", str(p), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "Traceback" not in err, err
    assert err.startswith(f"mmctl sweep: error: {p}: [[axis]] #1 (key = 'compensation.k12'): "
                          f"value -1.0 is rejected"), err
    assert not out.exists()                      # nothing ran, nothing written
    assert main(["sweep", str(tmp_path / "missing.toml")]) == 2
    assert "not found" in capsys.readouterr().err
