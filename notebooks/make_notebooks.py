"""Build the notebooks of this folder from the cell sources below, executed.

    python notebooks/make_notebooks.py --execute [NAME ...]  # write, run, keep outputs
    python notebooks/make_notebooks.py [NAME ...]            # write without outputs
    python notebooks/make_notebooks.py --check               # exit 1 if cells differ

The cells of the .ipynb files are generated, never edited by hand: edit them here and
rerun with ``--execute``, which runs each notebook in a fresh kernel (this checkout's
mmctl on PYTHONPATH, a temporary working directory for the result folders) at its
full horizon, and writes it with its outputs (figures as PNG) so the committed files
teach without being run (fixed cell ids, one source line per JSON line).
``tests/test_notebooks.py`` checks that the committed cells match this script (the
outputs are not compared) and executes the notebooks on short horizons.

Parameters the tests shorten: ``MMCTL_NB_DURATION`` (simulated seconds) overrides the
``DURATION`` variable at the top of 02, 03, 04, 05 and 06.
"""
from __future__ import annotations

import sys
from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

HERE = Path(__file__).resolve().parent

KERNELSPEC = {"name": "python3", "display_name": "Python 3 (ipykernel)", "language": "python"}

# a helper every notebook defines: figures are matplotlib ``Figure`` objects drawn on the
# Agg canvas (as mmctl.analysis.figures makes them), shown as PNG whatever the backend
SHOW = '''\
import io

from IPython.display import HTML, JSON, Image, display


def show(fig, dpi=90):
    """Display a matplotlib Figure inline as a PNG (no pyplot, no backend needed)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    display(Image(buf.getvalue(), format="png"))'''


def md(cell_id: str, text: str):
    return new_markdown_cell(text.strip("\n"), id=cell_id)


def code(cell_id: str, text: str):
    return new_code_cell(text.strip("\n"), id=cell_id)


# ------------------------------------------------------------------------------ 01
NB01 = [
    md("title", """
# 01 · Model validation: Pinocchio against the closed form

mmctl takes every rigid-body quantity of the plant (M, M⁻¹, C, G, forward dynamics)
from **Pinocchio**, on a URDF generated from the paper's Table 2. The paper gives the
same arms in closed form (eq. 64, `mmctl.models.ClosedFormTwoLink`):

    P1 = J1 + m1 ra1² + m2 r1² + J2 + m2 ra2²,  P2 = m2 r1 ra2,  P3 = J2 + m2 ra2²
    M  = [[P1 + 2 P2 cos q2,  P3 + P2 cos q2],
          [P3 + P2 cos q2,    P3           ]]

This notebook compares the two on one Table-2 arm at random states, then plots the
entries of M over q2 from both sources.
"""),
    code("parameters", """
ARM = "R-1"         # any of R-1 .. R-7
N_RANDOM = 1000     # random states
SEED = 0
TOLERANCE = 1e-9    # the tolerance of `mmctl validate`
"""),
    code("imports", """
import numpy as np
from matplotlib.figure import Figure

from mmctl.models import (STANDARD_GRAVITY, TABLE2, ClosedFormTwoLink, Formation, load_arm,
                          validate_table2)

""" + SHOW),
    md("models-md", """
## The two models

`load_arm` builds the Pinocchio model from the generated URDF; a one-arm `Formation`
gives the vectorised dynamics the simulator uses, in each gravity mode (`paper`: the
constant G = [9.8, 9.8] of Table 3; `physical`: the model's own gravity torque, with
gravity along −y of the arm's vertical plane; `none`).
"""),
    code("models", """
arm = load_arm(ARM)
params = TABLE2[ARM]
closed = ClosedFormTwoLink(params)
form = {mode: Formation([arm], gravity=mode) for mode in ("paper", "physical", "none")}

print(arm)
print(params)
print(f"P1 = {params.P1:.4f}, P2 = {params.P2:.4f}, P3 = {params.P3:.4f} kg m^2")
print("world gravity of the physical mode:", form["physical"].world_gravity, "m/s^2")
"""),
    md("compare-md", """
## Random states

q uniform in [−2π, 2π], q̇ in [−5, 5] rad/s, τ in [−50, 50] N·m. Pinocchio: CRBA (M),
`computeMinverse` (M⁻¹), `computeCoriolisMatrix` (C), `computeGeneralizedGravity` (G,
physical mode) and ABA (q̈ with the paper's constant G). Closed form: eq. 64, its
inverse, and M⁻¹(τ − C q̇ − G).
"""),
    code("validation", """
rng = np.random.default_rng(SEED)
q = rng.uniform(-2 * np.pi, 2 * np.pi, (N_RANDOM, 2))
dq = rng.uniform(-5.0, 5.0, (N_RANDOM, 2))
tau = rng.uniform(-50.0, 50.0, (N_RANDOM, 2))

pin_vals = {k: [] for k in ("M", "Minv", "C", "G", "ddq")}
for qs, dqs, taus in zip(q, dq, tau):
    Q, DQ, TAU = qs[None], dqs[None], taus[None]      # shape (n arms = 1, N joints = 2)
    pin_vals["M"].append(form["none"].mass_matrix(Q)[0])
    pin_vals["Minv"].append(form["none"].inverse_mass(Q)[0])
    pin_vals["C"].append(form["none"].coriolis(Q, DQ)[0])
    pin_vals["G"].append(form["physical"].gravity(Q)[0])
    pin_vals["ddq"].append(form["paper"].forward_dynamics(Q, DQ, TAU)[0])
pin_vals = {k: np.array(v) for k, v in pin_vals.items()}

M_cf = closed.mass_matrix(q)
cf_vals = {"M": M_cf,
           "Minv": np.linalg.inv(M_cf),
           "C": closed.coriolis(q, dq),
           "G": closed.gravity_physical(q, STANDARD_GRAVITY),
           "ddq": closed.forward_dynamics(q, dq, tau, form["paper"].paper_gravity[0])}

errors = {k: float(np.abs(pin_vals[k] - cf_vals[k]).max()) for k in pin_vals}
print(f"{ARM}: Pinocchio vs closed form (eq. 64) over {N_RANDOM} random states (seed {SEED})")
for k, err in errors.items():
    ref = float(np.abs(cf_vals[k]).max())
    print(f"  {k:5s} max abs error {err:.3e}   (largest entry {ref:9.3g}, relative {err / ref:.1e})")
min_eig = float(np.linalg.eigvalsh(pin_vals["M"]).min())
asym = float(np.abs(pin_vals["M"] - np.swapaxes(pin_vals["M"], 1, 2)).max())
print(f"  M symmetric (max |M - M^T| = {asym:.1e}), positive definite (min eigenvalue {min_eig:.4g})")
max_error = max(errors.values())
verdict = "PASS" if max_error <= TOLERANCE and min_eig > 0 else "FAIL"
print(f"overall max abs error: {max_error:.3e} (tolerance {TOLERANCE:g}) {verdict}")
"""),
    md("validate-md", """
The same check as `mmctl validate` (random states plus edge cases q2 = 0, ±π, ±π/2 and
velocities up to 30 rad/s, on the combined formation model):
"""),
    code("validate", """
report = validate_table2(n_random=N_RANDOM, seed=SEED, tolerance=TOLERANCE, names=[ARM])
print(report.format_table())
"""),
    md("plot-md", """
## M over q2

Eq. 64 says M depends on q2 only (q1 is the base rotation about the joint axis):
"""),
    code("q1-independence", """
q2_test = 0.4
dM = max(float(np.abs(arm.mass_matrix([q1, q2_test]) - arm.mass_matrix([0.0, q2_test])).max())
         for q1 in np.linspace(-np.pi, np.pi, 13))
print(f"max |M(q1, {q2_test}) - M(0, {q2_test})| over 13 values of q1: {dM:.2e}")
"""),
    code("plot-M", """
q2 = np.linspace(-np.pi, np.pi, 181)
grid = np.column_stack([np.zeros_like(q2), q2])
M_pin = np.array([arm.mass_matrix(x) for x in grid])
M_closed = closed.mass_matrix(grid)

fig = Figure(figsize=(9, 6.5), layout="constrained")
ax, axe = fig.subplots(2, 1, sharex=True, height_ratios=[3, 1])
for (i, j), color in zip([(0, 0), (0, 1), (1, 1)], ["C0", "C1", "C2"]):
    name = f"M{i + 1}{j + 1}"
    ax.plot(q2, M_pin[:, i, j], color=color, lw=2.0, label=f"{name} Pinocchio (CRBA)")
    ax.plot(q2[::6], M_closed[::6, i, j], "o", ms=6, mfc="none", color=color,
            label=f"{name} closed form (eq. 64)")
    axe.semilogy(q2, np.abs(M_pin[:, i, j] - M_closed[:, i, j]) + 1e-18, color=color, label=name)
ax.set_ylabel("M entry (kg m²)")
ax.set_title(f"{ARM}: mass matrix over q2 (q1 = 0); M21 = M12")
ax.set_ylim(top=1.3 * M_pin.max())           # room for the legend
ax.legend(ncol=3, fontsize=8, loc="upper center")
ax.grid(alpha=0.3)
axe.set_ylabel("|Pinocchio − eq. 64|")
axe.set_xlabel("q2 (rad)")
axe.set_xticks(np.linspace(-np.pi, np.pi, 5), ["−π", "−π/2", "0", "π/2", "π"])
axe.grid(alpha=0.3)
show(fig)
"""),
]

# ------------------------------------------------------------------------------ 02
NB02 = [
    md("title", """
# 02 · Paper reproduction: Figures 5-9 and the metrics

The paper's Section-4 experiment (`mmctl/scenarios/paper.toml`, the defended reading
of Tables 2-3; `paper-literal.toml` is the printed one): seven Table-2 arms following a
sinusoidal leader over a directed graph, with the distributed observer, QPPC, the
AGITSMC sliding surface, the CNNODP critic learner and fault compensation.

The paper's horizon is 350 s (about 2.5 minutes of computing here); the default below
is 40 s, past the QPPC convergence time Ta = 20 s, so the "after Ta" measures and
panels are filled. **Set `DURATION = 350.0` for the full run.** The actuator fault of
`paper.toml` starts at t = 100 s; a run that ends before it but after Ta gets the same
fault moved to halfway between Ta and its end (30 s for 40 s), after the transient.
"""),
    code("parameters", """
import os

DURATION = 40.0   # simulated seconds (past Ta = 20 s); 350.0 is the paper's horizon
DURATION = float(os.environ.get("MMCTL_NB_DURATION", DURATION))   # the tests shorten it
"""),
    code("imports", """
import html as html_lib
from pathlib import Path

from mmctl.analysis import figures
from mmctl.analysis.pipeline import run_and_save
from mmctl.sim.scenario import load_scenario

""" + SHOW),
    code("scenario", """
scenario = load_scenario("paper")
Ta = scenario.qppc.Ta
if Ta < DURATION <= min(f.onset for f in scenario.faults):
    # the fault would come after the end: move it after the transient, within the run
    onset = 0.5 * (Ta + DURATION)
    scenario = scenario.with_overrides(
        {"faults": [{**f, "onset": onset} for f in scenario.raw["faults"]]})
    print(f"fault onset moved to {onset:g} s (paper.toml: 100 s, after this run's end)")
print(f"{scenario.name}: {scenario.description}")
print("arms:", ", ".join(scenario.formation.arms), "| gravity:", scenario.formation.gravity)
print(f"dt = {scenario.simulation.dt:g} s, Ta = {scenario.qppc.Ta:g} s, "
      f"fault onsets: {[f.onset for f in scenario.faults]} s, horizon here: {DURATION:g} s")
"""),
    md("run-md", """
## Run

`run_and_save` simulates and writes the result folder (`trajectory.npz`, `meta.json`,
`metrics.json`) under `results/` of the working directory, the same folder
`mmctl run` writes, which `mmctl view` turns into HTML.
"""),
    code("run", """
OUT = Path("results") / f"nb02_paper_{DURATION:g}s"
res, metrics, out = run_and_save(scenario, OUT, duration=DURATION, progress=False,
                                 figures=False)
print(f"status {res.status}: {res.meta['t_end']:g} of {DURATION:g} s simulated in "
      f"{res.wall_time_s:.1f} s; results in {out}")
"""),
    md("figures-md", """
## Figures 5-9

Drawn by `mmctl.analysis.figures` from the logged trajectory (and saved into the result
folder, as `mmctl run` does). Figure 3, the communication graph, first:
"""),
    code("graph", """
show(figures.fig03_graph(res.meta))
"""),
    code("figures", """
FIGURES = [("fig05_angle_tracking", figures.fig05_angle_tracking),
           ("fig06_tracking_errors", figures.fig06_tracking_errors),
           ("fig07_control_inputs", figures.fig07_control_inputs),
           ("fig08_observer_errors", figures.fig08_observer_errors),
           ("fig09_critic_weights", figures.fig09_critic_weights)]
for name, make in FIGURES:
    fig = make(res.traj, res.meta)
    show(fig, dpi=75)
    figures.save_figure(fig, out / f"{name}.png")
"""),
    md("metrics-md", """
## Metrics

`metrics.json` of the run (definitions in `docs/notes/analysis.md`). Quantities "after
Ta" are `None` when the run is shorter than Ta.
"""),
    code("metrics", """
def fmt(x):
    return "n/a" if x is None else (f"{x:.4g}" if isinstance(x, float) else str(x))

conv = metrics["convergence"]
rows = [
    ("status", metrics["status"]),
    ("simulated (s)", metrics["t_end"]),
    ("IAE per joint", metrics["per_joint"]["IAE"]),
    ("ITAE per joint", metrics["per_joint"]["ITAE"]),
    ("ISV per joint", metrics["per_joint"]["ISV"]),
    ("max |E| after Ta (rad)", metrics["max_abs_E_after_Ta"]["overall"]),
    ("max |q - q_L| after Ta (rad)", metrics["max_abs_tracking_error_after_Ta"]["overall"]),
    ("peak |tau_cmd| (N m)", metrics["peak_abs_tau"]["overall"]),
    ("envelope violations", metrics["envelope_violations"]),
    ("final observer error, position (rad)", metrics["final_observer_error"]["max_position"]),
    ("final observer error, velocity (rad/s)", metrics["final_observer_error"]["max_velocity"]),
    ("settling time (s)", conv["settling_time_s"]),
]
for label, value in rows:
    shown = "[" + ", ".join(fmt(v) for v in value) + "]" if isinstance(value, list) else fmt(value)
    print(f"{label:40s} {shown}")
display(JSON(metrics, expanded=False))
"""),
    md("widget-md", """
## Try the gains

β0 (`[qppc] beta0`, the funnel's initial width), λ (`[learner] lam`, the critic's
effort weight) and k12 (`[compensation] k12`, the fault-compensation gain) of a small
formation: the first three arms of `paper.toml` on a chain graph, 3 s. Each slider
re-runs the simulation (under a second: the time is printed) and redraws its tracking
error. Without a widget frontend (a static view of this notebook) the sliders show as
text and the figure is the first rendering, at the scenario's own gains.
"""),
    code("widget", """
import time

import numpy as np
from matplotlib.figure import Figure

from mmctl import simulate

WIDGET_DURATION = 3.0     # simulated seconds per slider move
SMALL = {"formation": {"arms": ["R-1", "R-2", "R-3"]},
         "graph": {"edges": [[1, 2], [2, 3]], "pinned": [1]}}
base = load_scenario("paper")


def tracking_png(beta0, lam, k12):
    \"\"\"Run the small formation at these gains; (PNG of its tracking error, seconds).\"\"\"
    start = time.perf_counter()
    scen = base.with_overrides({**SMALL, "qppc": {"beta0": beta0}, "learner": {"lam": lam},
                                "compensation": {"k12": k12}})
    run = simulate(scen, duration=WIDGET_DURATION, progress=False)
    seconds = time.perf_counter() - start
    t = run.traj["t"]
    err = np.abs(run.traj["q"] - run.traj["q_L"][:, None, :]).max(axis=1)   # worst arm
    fig = Figure(figsize=(8, 3.2), layout="constrained")
    ax = fig.subplots()
    for j in range(err.shape[1]):
        ax.semilogy(t, err[:, j] + 1e-12, label=f"joint {j + 1}")
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("max over arms |q_i − q_L| (rad)")
    ax.set_title(f"β0 = {beta0:g}, λ = {lam:g}, k12 = {k12:g}: {run.status}, "
                 f"run {seconds:.2f} s")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    return Image(buf.getvalue(), format="png"), seconds


first, seconds = tracking_png(base.qppc.beta0, base.learner.params.lam, base.compensation.k12)
print(f"widget run: {WIDGET_DURATION:g} s of {len(SMALL['formation']['arms'])} arms "
      f"in {seconds:.2f} s")
figure = display(first, display_id=True)          # the first rendering, updated in place

try:
    import ipywidgets as widgets
except ImportError:
    print("ipywidgets is not installed: pip install ipywidgets for the sliders")
else:
    sliders = {
        "beta0": widgets.FloatSlider(value=base.qppc.beta0, min=2.0, max=20.0, step=1.0,
                                     description="β0", continuous_update=False),
        "lam": widgets.FloatLogSlider(value=base.learner.params.lam, base=10, min=0, max=2.5,
                                      description="λ", continuous_update=False),
        "k12": widgets.FloatSlider(value=base.compensation.k12, min=5.0, max=100.0, step=5.0,
                                   description="k12", continuous_update=False)}
    timing = widgets.Label(f"last run: {seconds:.2f} s")

    def redraw(_change=None):
        png, took = tracking_png(**{k: s.value for k, s in sliders.items()})
        figure.update(png)
        timing.value = f"last run: {took:.2f} s"

    for s in sliders.values():
        s.observe(redraw, names="value")
    display(widgets.HBox([*sliders.values(), timing]))
"""),
    md("meshcat-md", """
## The formation in Meshcat

`mmctl.viz.meshcat_html.render_run_html` writes the run as one self-contained HTML file
(`formation.html` in the result folder: the arms at their base poses and the leader's
reference as a translucent ghost, animated, no server and no network needed). It is
embedded below; the file opens in any browser too.
"""),
    code("meshcat", """
try:
    from mmctl.viz.meshcat_html import render_run_html
except ImportError as exc:
    render_run_html = None
    print(f"Meshcat view skipped: mmctl.viz.meshcat_html is not available ({exc})")

if render_run_html is not None:
    fps = 10 if DURATION <= 60 else 5     # frames per simulated second (keeps long runs small)
    html_path = render_run_html(out, fps=fps)
    page = html_path.read_text(encoding="utf-8")
    print(f"{html_path}: {html_path.stat().st_size / 1e6:.2f} MB, self-contained")
    display(HTML(f'<div><iframe srcdoc="{html_lib.escape(page, quote=True)}" '
                 'style="width: 100%; height: 540px; border: 0"></iframe></div>'))
"""),
]

# ------------------------------------------------------------------------------ 03
NB03 = [
    md("title", """
# 03 · Swap an arm: your own 3-link arm in `any-arm`

Nothing in mmctl's control stack is specific to the paper's planar two-link arms: the
observer, QPPC, sliding surface, learner and fault compensation are vectorised over
(arms × joints), and the plant comes from Pinocchio. This notebook brings **your own
arm**: it writes a 3-link planar URDF, checks it against a hand-derived closed-form
model, and runs a formation of four of them on the `any-arm` gain set, through a
scenario file of five lines that `extends = "any-arm"`.

The arm and its closed form are `examples/closed_form_3link.py` (class
`ThreeLinkPlanar`: M, C, G derived by hand; `urdf()`: the URDF of the same
parameters). 15 s of simulated time by default: past `any-arm`'s funnel time
Ta = 5 s and the 20 % actuator fault the scenario file puts on arm 3 at t = 10 s,
after the transient.
"""),
    code("parameters", """
import os

DURATION = 15.0   # simulated seconds: past Ta = 5 s and the fault at 10 s
DURATION = float(os.environ.get("MMCTL_NB_DURATION", DURATION))   # the tests shorten it
"""),
    code("imports", """
import html as html_lib
import importlib.util
import shutil
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import mmctl
from mmctl.analysis import figures
from mmctl.analysis.pipeline import run_and_save
from mmctl.models import load_arm, load_user_model, validate_user_model
from mmctl.sim.engine import System
from mmctl.sim.scenario import load_scenario

""" + SHOW),
    md("urdf-md", """
## Your URDF

`urdf()` of the example writes the arm from its parameters (lengths, centres of mass,
masses, inertias; three revolute joints about z, gravity along −y of the arm's plane,
said by `<mmctl gravity="0 -9.81 0"/>`). The example lives in the repository's
`examples/` folder, next to the `mmctl` package of this checkout.
"""),
    code("urdf", """
EXAMPLE = Path(mmctl.__file__).resolve().parents[1] / "examples" / "closed_form_3link.py"
spec = importlib.util.spec_from_file_location("closed_form_3link", EXAMPLE)
example = importlib.util.module_from_spec(spec)
spec.loader.exec_module(example)

URDF = Path("my_3link.urdf")
URDF.write_text(example.urdf(), encoding="utf-8")
arm = load_arm(str(URDF))
print(f"wrote {URDF} ({URDF.stat().st_size} bytes) from {EXAMPLE.name}'s urdf()")
print(arm)
print("parameters:", example.DEFAULT_PARAMS)
"""),
    md("validate-md", """
## Validate it against the closed form

Your model file goes next to your URDF (here: a copy of the example). The check
`mmctl validate my_3link.urdf --model closed_form_3link.py:ThreeLinkPlanar` runs, in
Python: M, C, C q̇ and G of Pinocchio (on the URDF) against the hand-derived ones, at
200 random states plus edge cases, relative error ≤ 1e-9.
"""),
    code("validate", """
shutil.copy(EXAMPLE, "closed_form_3link.py")
user = load_user_model("closed_form_3link.py:ThreeLinkPlanar")
report = validate_user_model(arm, user, n_random=200, seed=0)
print(report.format_table())
print("PASS" if report.passed else "FAIL")
"""),
    md("scenario-md", """
## The scenario: `extends = "any-arm"`

A scenario file holds only what differs from the one it extends: here the arms (your
URDF, four times, spaced along the joint axis so they do not overlap in the view) and
one actuator fault. Every per-joint vector of `any-arm` is a scalar or derived from
the arm, so the same gains fit three joints.
"""),
    code("scenario", """
SCENARIO = '''\\
extends = "any-arm"
name = "my-3link"
description = "4 x my own 3-link planar arm on any-arm's gain set"

[formation]
arms = ["my_3link.urdf", "my_3link.urdf", "my_3link.urdf", "my_3link.urdf"]
base_poses = [[0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.8, 0.0, 0.0, 0.0],
              [0.0, 0.0, 1.6, 0.0, 0.0, 0.0], [0.0, 0.0, 2.4, 0.0, 0.0, 0.0]]

[[faults]]          # arm 3 keeps 80 % of its torque from t = 10 s, plus a bias
arms = [3]
Phi = 0.8
delta_bias = 0.5
onset = 10.0
'''
Path("my_3link.toml").write_text(SCENARIO, encoding="utf-8")
scenario = load_scenario("my_3link.toml")
bases = ", ".join(Path(b).stem for b in scenario.extends)
print(f"{scenario.name}: {scenario.description} (extends {bases})")
print(f"dt = {scenario.simulation.dt:g} s, Ta = {scenario.qppc.Ta:g} s, fault onsets "
      f"{[f.onset for f in scenario.faults]} s, horizon here: {DURATION:g} s")
"""),
    md("stack-md", """
## Same stack, different plant

`System` builds everything a scenario describes; the component classes are the same as
for the paper's formation, only the shapes differ.
"""),
    code("stack", """
def describe(system):
    c = system.controller
    return {"plant": repr(system.formation),
            "stack": " / ".join(type(x).__name__ for x in
                                (system.observer, c.qppc, c.surface, c.learner, c.compensator)),
            "shape (arms, joints)": (system.n, system.N)}

for label, s in (("paper", System(load_scenario("paper"))), ("my-3link", System(scenario))):
    for key, value in describe(s).items():
        print(f"{label:9s} {key:20s} {value}")
"""),
    md("run-md", """
## Run
"""),
    code("run", """
OUT = Path("results") / f"nb03_my_3link_{DURATION:g}s"
res, metrics, out = run_and_save(scenario, OUT, duration=DURATION, progress=False,
                                 figures=False)
print(f"status {res.status}: {res.meta['t_end']:g} of {DURATION:g} s simulated in "
      f"{res.wall_time_s:.1f} s; results in {out}")
"""),
    md("errors-md", """
## Tracking errors

The leader-tracking error q_i − q_L (per joint, worst arm), then Figure 6 of the paper
for three joints: the QPPC error E = q − q̂ inside its envelope.
"""),
    code("tracking", """
t = res.traj["t"]
track = np.abs(res.traj["q"] - res.traj["q_L"][:, None, :])    # (T, arms, joints)
worst = track.max(axis=1)                                      # worst arm, per joint
overall = track.max(axis=(1, 2))

fig = Figure(figsize=(10, 4.5), layout="constrained")
ax = fig.subplots()
for j in range(worst.shape[1]):
    ax.semilogy(t, worst[:, j] + 1e-12, lw=1.2, label=f"joint {j + 1}")
ax.semilogy(t, overall + 1e-12, "k--", lw=1.5, label="max over arms and joints")
ax.axvline(scenario.qppc.Ta, color="0.5", ls=":", label="Ta")
for f in scenario.faults:
    if f.onset < t[-1]:
        ax.axvline(f.onset, color="C3", ls=":", label="fault onset (arm 3)")
ax.set_xlabel("time t (s)")
ax.set_ylabel("max over arms |q_i − q_L| (rad)")
ax.set_title(f"{scenario.name}: leader tracking error")
ax.grid(alpha=0.3, which="both")
ax.legend(fontsize=8, ncol=3)
show(fig)

initial_error, final_error = float(overall[0]), float(overall[-1])
print(f"tracking error max |q - q_L|: initial {initial_error:.4f} rad, "
      f"final {final_error:.2e} rad at t = {t[-1]:g} s")
"""),
    code("fig06", """
show(figures.fig06_tracking_errors(res.traj, res.meta))
print(f"peak |tau_cmd| {metrics['peak_abs_tau']['overall']:.4g} N m, "
      f"envelope violations {metrics['envelope_violations']}")
"""),
    md("meshcat-md", """
## A live Meshcat view

`mmctl.viz.meshcat_live.start_live_visualizer` starts meshcat's server (ZeroMQ and
web server on the loopback interface only) and returns a `meshcat.Visualizer` on it;
`replay_scene` sends it the scene mmctl's viz layer builds (`render_run_html`: the
arms at their base poses, drawn as their kinematic skeleton since this URDF has no
`<visual>`, the leader's reference as a translucent ghost, animated). The live view
is at the printed URL while this kernel runs; `vis[...]` takes further meshcat
commands. Where no server can start within the timeout (a sandbox, no free port),
the same scene is embedded as the offline page `formation.html`, which needs no
server.
"""),
    code("meshcat", """
import warnings

from mmctl.viz.meshcat_html import render_run_html
from mmctl.viz.meshcat_live import LiveViewError, replay_scene, start_live_visualizer

with warnings.catch_warnings():
    warnings.simplefilter("ignore")              # "links have no <visual>": skeleton drawn
    html_path = render_run_html(out, fps=20)
page = html_path.read_text(encoding="utf-8")
try:
    vis = start_live_visualizer(timeout=15.0)
    counts = replay_scene(vis, page)
except LiveViewError as exc:
    vis = None
    print(f"no live Meshcat server ({exc}): the offline page {html_path} "
          f"({html_path.stat().st_size / 1e6:.2f} MB) instead")
    display(HTML(f'<div><iframe srcdoc="{html_lib.escape(page, quote=True)}" '
                 'style="width: 100%; height: 540px; border: 0"></iframe></div>'))
else:
    print(f"live Meshcat view at {vis.url()} ({counts['sent']} commands sent, "
          f"{counts['cloned']} clones); offline copy: {html_path}")
    display(HTML(f'<div><iframe src="{vis.url()}" '
                 'style="width: 100%; height: 540px; border: 0"></iframe></div>'))
"""),
    code("close", """
if vis is not None:
    vis.window.close()          # stops the server this notebook started
    print("Meshcat server stopped")
"""),
    md("next-md", """
## Your arm next

Any URDF works the same way: `arms = ["path/to/your.urdf", ...]` in a file that
`extends = "any-arm"` (or `load_scenario("any-arm").with_overrides({"formation":
{"arms": ["ur10"] * 4}})` for an example-robot-data arm), and `mmctl validate
your.urdf --model your_model.py:YourClass` if you have its closed form.
"""),
]

# ------------------------------------------------------------------------------ 04
NB04 = [
    md("title", """
# 04 · A campaign: a parameter sweep and a fault campaign on Dask

One run answers one question; a control study asks many: how IAE depends on the
learner's λ and the compensation gain k12, how robust that is to the initial state,
which arm and joint suffer most from a fault. A **campaign file** is a base scenario plus
axes (`docs/campaigns.md`); `mmctl sweep` (here: `Campaign.run`) expands the product,
validates every run before the first starts, runs them on Dask distributed and writes
`runs.parquet`, `runs.csv`, per-run metrics, plots and `report.md`.

This notebook starts one local Dask cluster (two worker processes) and runs, on a short
horizon, a 3 × 2 grid × 2 random initial states (12 runs), then a small single-fault
campaign, 30 s per run: past the QPPC convergence time Ta = 20 s, so the after-Ta
measures are filled, with the campaign's faults halfway between Ta and the end (25 s),
after the transient.
"""),
    code("parameters", """
import os

DURATION = 30.0     # simulated seconds per run (past Ta = 20 s)
DURATION = float(os.environ.get("MMCTL_NB_DURATION", DURATION))   # the tests shorten it
WORKERS = 2
"""),
    code("imports", """
from pathlib import Path

from distributed import Client, LocalCluster

from mmctl.campaign import Campaign, plots
from mmctl.sim.scenario import load_scenario

Ta = load_scenario("paper").qppc.Ta
# faults after the transient: halfway between Ta and the end (mid-run if the run is short)
ONSET = 0.5 * (Ta + DURATION) if DURATION > Ta else 0.5 * DURATION

""" + SHOW),
    md("file-md", """
## The campaign file

Dotted keys name scenario values (`learner.lam`, `compensation.k12`, `initial.q`); a
random axis joins the product as `samples` rows, drawn from the campaign's `seed`.
"""),
    code("campaign", """
CAMPAIGN = [
    'name = "gains"',
    'scenario = "paper"',
    f"duration = {DURATION}",
    "seed = 1",
    "[[axis]]",
    'kind = "grid"',
    'key = "learner.lam"',
    "values = [5.0, 10.0, 20.0]",
    "[[axis]]",
    'kind = "grid"',
    'key = "compensation.k12"',
    "values = [25.0, 50.0]",
    "[[axis]]",
    'kind = "random"',
    'key = "initial.q"',
    'distribution = "uniform"',
    "low = [1.5, 1.5]",
    "high = [2.5, 2.5]",
    "samples = 2",
]
Path("gains.toml").write_text("\\n".join(CAMPAIGN) + "\\n")
camp = Campaign.load("gains.toml")
print(f"{len(camp)} runs of {camp.spec.duration:g} s: "
      + " x ".join(f"{len(a.points)} ({a.key})" for a in camp.spec.axes))
"""),
    code("cluster", """
cluster = LocalCluster(n_workers=WORKERS, threads_per_worker=1, processes=True,
                       dashboard_address=None)
client = Client(cluster)
print(f"Dask cluster: {len(client.scheduler_info()['workers'])} workers")
"""),
    code("run", """
df = camp.run(client, out_dir="results/nb04_gains", progress=False)
s = camp.last_summary
print(f"{s['runs']} runs: {s['ok']} ok, {s['stopped']} stopped, {s['failed']} failed "
      f"in {s['wall_time_s']:.1f} s wall")
df[["run_id", "learner.lam", "compensation.k12", "initial.q[0]", "initial.q[1]", "status",
    "IAE_j1", "IAE_j2", "ISV_j1", "peak_abs_tau"]]
"""),
    md("plots-md", """
## The sweep's plots

A heat map over the two grid axes (each cell: the mean over the random draws) and the
ECDFs of each measure over all runs. The same PNGs are in `results/nb04_gains/`.
"""),
    code("heatmap", """
show(plots.heatmap_figure(df, "learner.lam", "compensation.k12"))
"""),
    code("ecdf", """
show(plots.ecdf_figure(df))
"""),
    md("faults-md", """
## A single-fault campaign

One fault (Φ = 0.5, from `ONSET`, after the transient) on one arm and one joint per
run: arms 1, 4 and 7 × both joints. The matrix shows, per faulty arm and joint, the worst tracking error after
Ta and the mean IAE.
"""),
    code("faults", """
faults = Campaign.from_dict({
    "name": "faults", "scenario": "paper", "duration": DURATION,
    "axis": [{"kind": "faults", "arms": [1, 4, 7], "joints": "all",
              "onsets": [ONSET], "Phi": [0.5]}]})
fdf = faults.run(client, out_dir="results/nb04_faults", progress=False)
print(f"{len(fdf)} runs: {int(fdf['ok'].sum())} ok")
show(plots.fault_matrix_figure(fdf, n_arms=7, dof=2))
"""),
    code("report", """
print(Path("results/nb04_gains/report.md").read_text()[:1200])
"""),
    code("close", """
client.close()
cluster.close()
"""),
]

# ------------------------------------------------------------------------------ 05
NB05 = [
    md("title", """
# 05 · Your own loop: `Controller.update` on a MuJoCo plant

`simulate` runs the controller and the plant in one compiled loop. When the plant is
yours (a simulator, a robot driver, a ROS node), the controller runs alone:
`mmctl.Controller` is the formation's control law as an I/O system, one
`tau = ctrl.update(t, q, dq)` per period `ctrl.dt`. This notebook writes that loop
around a **MuJoCo** plant (`mmctl.sim.plants_factory.make_plant(scenario, "mujoco")`:
the same arms, base poses, gravity, faults and disturbance the engine would
integrate), checks it against `simulate`, then lets MuJoCo use the URDF's own joint
damping and friction, dynamics the controller's model does not have.

The scenario is `any-arm` on four Unitree z1 arms (6 joints; its URDF has damping 1–2
and friction 1–2), 8 s by default: past Ta = 5 s, with a 20 % actuator fault on arm 2
from halfway between Ta and the end (6.5 s), after the transient.
"""),
    code("parameters", """
import os

DURATION = 8.0    # simulated seconds (past Ta = 5 s)
DURATION = float(os.environ.get("MMCTL_NB_DURATION", DURATION))   # the tests shorten it
"""),
    code("imports", """
import time

import numpy as np
from matplotlib.figure import Figure

from mmctl import Controller, load_scenario, simulate
from mmctl.sim.plants_factory import make_plant

""" + SHOW),
    code("scenario", """
base = load_scenario("any-arm")
Ta = base.qppc.Ta
onset = 0.5 * (Ta + DURATION) if DURATION > Ta else 0.5 * DURATION
scenario = base.with_overrides({
    "formation": {"arms": ["z1"] * 4},
    "faults": [{"arms": [2], "joints": "all", "Phi": 0.8, "onset": onset}]})
print(f"{scenario.name} on {scenario.formation.arms[0]}: {len(scenario.formation.arms)} arms, "
      f"dt = {scenario.simulation.dt:g} s, Ta = {Ta:g} s, fault onset {onset:g} s, "
      f"horizon here: {DURATION:g} s")
"""),
    md("loop-md", """
## The loop

The plant applies the faults and the disturbance (they belong to the plant, not to
the controller); the controller sees only (t, q, q̇). Every `log_every` periods the loop
keeps q and the leader's q_L (`ctrl.state`), on the grid `simulate` logs.
"""),
    code("loop", """
def run_loop(scenario, duration, dynamics="rigid"):
    \"\"\"Controller.update over a MuJoCo plant; (t, q, q_L) every log period, seconds.\"\"\"
    ctrl = Controller(scenario)
    plant = make_plant(scenario, "mujoco", dynamics=dynamics)
    q, dq = ctrl.initial_state()
    ctrl.reset(q, dq)
    plant.reset(q, dq)
    dt, every = ctrl.dt, scenario.simulation.log_every
    steps = int(round(duration / dt))
    ts, qs, qLs = [], [], []
    start = time.perf_counter()
    for k in range(steps + 1):
        t = k * dt
        tau = ctrl.update(t, q, dq)          # the control law: one period
        if k % every == 0:
            ts.append(t)
            qs.append(q.copy())
            qLs.append(ctrl.state.leader_q)
        if k < steps:
            q, dq = plant.step(tau)          # MuJoCo: one mj_step under tau
    return np.array(ts), np.array(qs), np.array(qLs), time.perf_counter() - start


t, q_mine, qL_mine, seconds = run_loop(scenario, DURATION)
print(f"my loop on MuJoCo (rigid): {len(t) - 1} log periods, "
      f"{int(round(DURATION / scenario.simulation.dt))} steps in {seconds:.1f} s")
"""),
    md("compare-md", """
## Against `simulate`

`simulate` integrates the same scenario with mmctl's engine (Pinocchio). With
`dynamics="rigid"` MuJoCo integrates the same rigid-body model (semi-implicit Euler,
no URDF damping, friction or limits), so the two trajectories differ only by
floating-point rounding:
"""),
    code("compare", """
res = simulate(scenario, duration=DURATION, progress=False)
assert res.traj["q"].shape == q_mine.shape, (res.traj["q"].shape, q_mine.shape)
err_sim = np.abs(res.traj["q"] - res.traj["q_L"][:, None, :]).max(axis=(1, 2))
err_mine = np.abs(q_mine - qL_mine[:, None, :]).max(axis=(1, 2))
diff = np.abs(res.traj["q"] - q_mine).max(axis=(1, 2))
print(f"simulate: status {res.status}, {res.wall_time_s:.1f} s")
print(f"max |q_mine - q_simulate| over the run: {diff.max():.3e} rad")

fig = Figure(figsize=(10, 5.5), layout="constrained")
ax, axd = fig.subplots(2, 1, sharex=True, height_ratios=[3, 1.2])
ax.semilogy(res.traj["t"], err_sim, lw=3, color="0.7", label="simulate (mmctl's engine)")
ax.semilogy(t, err_mine, "C0--", lw=1.2, label="my loop: Controller.update + MuJoCo")
ax.axvline(Ta, color="0.5", ls=":", label="Ta")
ax.set_ylabel("max |q_i − q_L| (rad)")
ax.set_title("leader tracking error, worst arm and joint")
ax.legend(fontsize=8)
ax.grid(alpha=0.3, which="both")
axd.semilogy(t, diff + 1e-18, "C1")
axd.set_ylabel("|q_mine − q_sim|")
axd.set_xlabel("time t (s)")
axd.grid(alpha=0.3, which="both")
show(fig)
"""),
    md("urdf-md", """
## The URDF's own dynamics

`dynamics="urdf"`: MuJoCo now applies z1's joint damping and friction loss
(`docs/plants.md`), unmodelled dynamics the controller has to reject. The same loop:
"""),
    code("urdf", """
t_u, q_urdf, qL_urdf, seconds_u = run_loop(scenario, DURATION, dynamics="urdf")
err_urdf = np.abs(q_urdf - qL_urdf[:, None, :]).max(axis=(1, 2))
gap = np.abs(q_urdf - q_mine).max(axis=(1, 2))
after = t >= min(Ta, t[-1])
print(f"my loop on MuJoCo (urdf): {seconds_u:.1f} s")
print(f"max |q_urdf - q_rigid| over the run: {gap.max():.3e} rad "
      f"(at t = {t[int(np.argmax(gap))]:g} s); "
      f"from t = {t[after][0]:g} s: {gap[after].max():.3e} rad")
print(f"final tracking error: rigid {err_mine[-1]:.2e} rad, urdf {err_urdf[-1]:.2e} rad")

fig = Figure(figsize=(10, 5.5), layout="constrained")
ax, axg = fig.subplots(2, 1, sharex=True, height_ratios=[3, 1.2])
ax.semilogy(t, err_mine, "C0", label="rigid (mmctl's model)")
ax.semilogy(t_u, err_urdf, "C3", label="urdf (damping and friction)")
ax.axvline(Ta, color="0.5", ls=":", label="Ta")
ax.set_ylabel("max |q_i − q_L| (rad)")
ax.set_title("leader tracking error on MuJoCo: rigid vs URDF dynamics")
ax.legend(fontsize=8)
ax.grid(alpha=0.3, which="both")
axg.semilogy(t, gap + 1e-18, "C2")
axg.set_ylabel("|q_urdf − q_rigid|")
axg.set_xlabel("time t (s)")
axg.grid(alpha=0.3, which="both")
show(fig)
"""),
]

# ------------------------------------------------------------------------------ 06
NB06 = [
    md("title", """
# 06 · Imperfect networks and sensors

The paper's observer assumes every neighbour's state arrives at once, always; its
controller reads exact q, q̇. Two optional scenario sections relax that
(`docs/networks.md`): **`[network]`** puts every message of the graph through a
delay (plus jitter), a communication period (zero-order hold) and packet loss
(Bernoulli or Gilbert–Elliott bursts), and **`[sensors]`** quantises q to an encoder's
counts, adds noise, and can differentiate q̇ from the counts. The controller sees only
what arrives and what is measured; the metrics use the true state.

This notebook sweeps the delay and the loss rate on `any-arm` (four UR5 arms on a
chain, target: max |q − q_L| after Ta < 0.02 rad), draws one edge's messages on a
timeline, and runs the realistic combination of the issue with and without the
readings of `any-arm-networked.toml`.
"""),
    code("parameters", """
import os

DURATION = 15.0   # simulated seconds per run (any-arm's horizon; past Ta = 5 s)
DURATION = float(os.environ.get("MMCTL_NB_DURATION", DURATION))   # the tests shorten it
"""),
    code("imports", """
import numpy as np
from matplotlib.figure import Figure

from mmctl import Controller, load_scenario, simulate
from mmctl.sim.network import Network

""" + SHOW),
    code("scenario", """
base = load_scenario("any-arm")
Ta = base.qppc.Ta
TARGET = 0.02                       # rad, max |q - q_L| after Ta (issue 20)


def after_ta(overrides):
    \"\"\"One run of any-arm with the given sections: (status, error after Ta, counts).\"\"\"
    res = simulate(base.with_overrides(overrides), duration=DURATION, progress=False)
    m = res.metrics
    err = m["max_abs_tracking_error_after_Ta"]["overall"] if res.ok else float("nan")
    return res.status, err, m.get("network")


status, ideal, _ = after_ta({})
print(f"{base.name}: {len(base.formation.arms)} x {base.formation.arms[0]}, "
      f"{DURATION:g} s, ideal network: {status}, error after Ta {ideal:.2e} rad")
"""),
    md("sweep-md", """
## The error against the delay and against the loss rate

Each axis alone: a constant delay on every edge (messages every step), then Bernoulli
loss (no delay). A lost message leaves the receiver holding the last one it got.
"""),
    code("sweep", """
delays = [0.0, 0.01, 0.03, 0.1, 0.3]            # s
losses = [0.0, 0.2, 0.5, 0.8, 0.95]             # rate
by_delay = [after_ta({"network": {"delay": d}}) for d in delays]
by_loss = [after_ta({"network": {"loss": p, "seed": 1}}) for p in losses]
for d, (st, e, c) in zip(delays, by_delay):
    print(f"delay {1e3 * d:5.0f} ms: {st:>4}  error {e:.2e} rad")
for p, (st, e, c) in zip(losses, by_loss):
    print(f"loss {100 * p:5.1f} %: {st:>4}  error {e:.2e} rad  "
          f"(lost {c['lost']} of {c['sent']} messages)")

fig = Figure(figsize=(10, 4), layout="constrained")
ax1, ax2 = fig.subplots(1, 2, sharey=True)
ax1.semilogy([1e3 * d for d in delays], [e for _, e, _ in by_delay], "o-")
ax1.set_xlabel("delay on every edge (ms)")
ax1.set_ylabel("max |q − q_L| after Ta (rad)")
ax2.semilogy([100 * p for p in losses], [e for _, e, _ in by_loss], "o-", color="C1")
ax2.set_xlabel("Bernoulli loss rate (%)")
for ax in (ax1, ax2):
    ax.axhline(TARGET, color="C3", ls="--", lw=1, label="target 0.02 rad")
    ax.grid(alpha=0.3, which="both")
ax1.legend(fontsize=8)
fig.suptitle(f"any-arm, {DURATION:g} s: each impairment alone")
show(fig)
"""),
    md("timeline-md", """
## One edge's messages on a timeline

`Network` runs the engine's own network kernel between the per-robot agents
(`Controller.agents()`): `deliver(k, messages)` returns what every agent holds at step
k. With the realistic combination (10 ms + up to 2 ms of jitter, 5 % loss, a message
every 10 ms), the age of what agent 2 holds from agent 1 is a sawtooth: it drops to the
message's delay when one arrives and keeps growing when one was lost.
"""),
    code("timeline", """
realistic = {"network": {"delay": 0.010, "jitter": 0.002, "loss": 0.05, "period": 0.01,
                         "seed": 1},
             "sensors": {"counts_per_rev": 2 ** 17, "velocity": "differentiated",
                         "velocity_cutoff": 50.0, "seed": 2}}
ctrl = Controller(base.with_overrides(realistic))
agents = ctrl.agents()
net = Network(ctrl)
msgs = {a.id: a.initial_message() for a in agents}
dt = ctrl.dt
steps = int(round(0.5 / dt))
age = np.empty(steps)
for k in range(steps):
    net.deliver(k, msgs)                # the messages' contents do not matter here
    age[k] = net.age(2, 1) * dt
t = np.arange(steps) * dt
arrivals = np.flatnonzero(np.diff(age) < 0) + 1
gaps = np.diff(t[arrivals])
print(f"{len(arrivals)} messages reached agent 2 from agent 1 in 0.5 s "
      f"(one sent every 10 ms); longest gap {1e3 * gaps.max():.0f} ms; "
      f"counts over all edges: {net.counts}")

fig = Figure(figsize=(10, 3.2), layout="constrained")
ax = fig.subplots()
ax.plot(1e3 * t, 1e3 * age, lw=1)
ax.plot(1e3 * t[arrivals], 1e3 * age[arrivals], "o", ms=3, label="a message arrives")
ax.set_xlabel("time (ms)")
ax.set_ylabel("age of the held message (ms)")
ax.set_title("edge 1 → 2: 10 ms + U(0, 2 ms) delay, 5 % loss, a message every 10 ms")
ax.legend(fontsize=8)
ax.grid(alpha=0.3)
show(fig)
"""),
    md("realistic-md", """
## The realistic combination, and the readings

`any-arm-networked.toml` is `any-arm.toml` with the realistic combination and its
readings on: the receivers bring what they hold up to their own time
(`leader_prediction`: the leader's time-stamped sample through its known model;
`neighbour_prediction`: q̂_j + v_j·age), and R-14 (a dead zone of the fault
compensator's adaptation at the encoders' noise floor, `docs/reproduction.md`). The
paper formation needs one more reading: `paper-networked.toml` (`docs/networks.md`).
"""),
    code("realistic", """
status, real, counts = after_ta(realistic)
net_file = load_scenario("any-arm-networked")
res = simulate(net_file, duration=DURATION, progress=False)
print(f"realistic combination on any-arm:     {status}, error after Ta {real:.2e} rad, "
      f"messages {counts}")
print(f"any-arm-networked.toml (readings on): {res.status}, error after Ta "
      f"{res.metrics['max_abs_tracking_error_after_Ta']['overall']:.2e} rad")
print(f"ideal network and sensors:            error after Ta {ideal:.2e} rad; "
      f"target {TARGET} rad")
"""),
]

NOTEBOOKS = {
    "01_model_validation.ipynb": NB01,
    "02_paper_reproduction.ipynb": NB02,
    "03_swap_an_arm.ipynb": NB03,
    "04_campaign.ipynb": NB04,
    "05_your_own_loop.ipynb": NB05,
    "06_networks.ipynb": NB06,
}


def build(cells) -> nbformat.NotebookNode:
    nb = new_notebook(cells=cells, metadata={"kernelspec": dict(KERNELSPEC),
                                              "language_info": {"name": "python"}})
    nbformat.validate(nb)
    return nb


def render(cells) -> str:
    return nbformat.writes(build(cells))


def sources(nb) -> list[tuple[str, str, str]]:
    """(id, type, source) of every cell: what the generator owns (not the outputs)."""
    return [(c.get("id"), c.cell_type, c.source) for c in nb.cells]


def stale(name: str) -> bool:
    """True if the committed notebook's cells differ from the generator's."""
    path = HERE / name
    if not path.is_file():
        return True
    return sources(nbformat.read(path, as_version=4)) != sources(build(NOTEBOOKS[name]))


def execute(nb, workdir: Path, timeout: int = 1800):
    """Run ``nb`` in a fresh kernel in ``workdir`` (its result folders go there), on this
    checkout's mmctl (PYTHONPATH); returns it with its outputs."""
    import os

    from nbclient import NotebookClient

    root = str(HERE.parent)
    old = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = os.pathsep.join([root] + ([old] if old else []))
    try:
        NotebookClient(nb, timeout=timeout, kernel_name=KERNELSPEC["name"],
                       record_timing=False,
                       resources={"metadata": {"path": str(workdir)}}).execute()
    finally:
        if old is None:
            os.environ.pop("PYTHONPATH", None)
        else:
            os.environ["PYTHONPATH"] = old
    return nb


def main(argv: list[str]) -> int:
    import tempfile
    import time

    check = "--check" in argv
    run = "--execute" in argv
    names = [a for a in argv if not a.startswith("--")] or list(NOTEBOOKS)
    unknown = [n for n in names if n not in NOTEBOOKS]
    if unknown:
        print(f"no such notebook: {', '.join(unknown)} (known: {', '.join(NOTEBOOKS)})")
        return 2
    if check:
        bad = [n for n in names if stale(n)]
        if bad:
            print("out of date (run python notebooks/make_notebooks.py --execute): "
                  + ", ".join(bad))
            return 1
        return 0
    for name in names:
        path = HERE / name
        nb = build(NOTEBOOKS[name])
        if run:
            start = time.perf_counter()
            with tempfile.TemporaryDirectory(prefix="mmctl-nb-") as tmp:
                execute(nb, Path(tmp))
            print(f"executed {name} in {time.perf_counter() - start:.0f} s")
        path.write_text(nbformat.writes(nb), encoding="utf-8")
        print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
