"""The notebooks in ``notebooks/`` run and show what they claim.

The committed notebooks are executed, with their outputs: their cells must be exactly
what ``notebooks/make_notebooks.py`` writes (ids, types, sources; the outputs are not
compared), every code cell must have run without an error, each file must stay under
2 MB and the figures are PNGs.

Each notebook is also executed here with nbclient in a fresh kernel on this checkout's
mmctl (PYTHONPATH; a last cell checks which mmctl the kernel imported), in a temporary
working directory (the result folders go there), on a short horizon set through the
``MMCTL_NB_DURATION`` environment variable the notebooks read. The outputs are then
checked: the validation error is below 1e-9; the paper run draws Figures 5-9, reports
``status: ok`` metrics, its gains panel re-runs in under a second and it embeds the
Meshcat view; the user's 3-link URDF passes the closed-form check, its formation's
tracking error ends below its initial value and it is shown live or offline; the
campaign notebook runs its sweep and fault campaign on Dask with every run ok; the
own-loop notebook's MuJoCo loop equals ``simulate`` to < 1e-9 rad and the URDF
dynamics move it measurably.

Kernel: the ``python3`` kernelspec if it runs this interpreter (same ``bin`` folder);
otherwise one is installed for this interpreter into a temporary prefix, found through
``JUPYTER_PATH`` (a fresh virtualenv, or a ``python3`` spec that points elsewhere).
"""
from __future__ import annotations

import base64
import html
import importlib.util
import json
import math
import os
import re
import shutil
import sys
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

ROOT = Path(__file__).resolve().parents[1]
NB_DIR = ROOT / "notebooks"
MAX_BYTES = 2_000_000       # a committed notebook, outputs included
CELL_TIMEOUT = 120          # s, per cell
STARTUP_TIMEOUT = 60        # s, kernel start
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

# simulated seconds per notebook. 03: the UR5 formation's error first grows (the wrist
# joints swing out, to ~3.5 rad at ~1.2 s) and is back below its initial 0.3 rad only
# from ~3.8 s on (0.07 rad at 5 s), so "final < initial" needs a horizon of 4-5 s.
DURATION_02 = 2.0
DURATION_03 = 5.0
DURATION_04 = 1.0
DURATION_05 = 1.0
DURATION_06 = 6.0           # past any-arm's Ta = 5 s


# --------------------------------------------------------------------------- kernel
def _python3_spec_runs_this_interpreter() -> bool:
    from jupyter_client.kernelspec import KernelSpecManager, NoSuchKernel
    try:
        spec = KernelSpecManager().get_kernel_spec("python3")
    except NoSuchKernel:
        return False
    exe = shutil.which(spec.argv[0]) if spec.argv else None
    return exe is not None and \
        Path(os.path.abspath(exe)).parent == Path(os.path.abspath(sys.executable)).parent


@pytest.fixture(scope="session")
def kernel_name(tmp_path_factory):
    mp = pytest.MonkeyPatch()         # the kernel imports this checkout's mmctl
    mp.setenv("PYTHONPATH", os.pathsep.join(
        [str(ROOT)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    if _python3_spec_runs_this_interpreter():
        yield "python3"
        mp.undo()
        return
    from ipykernel.kernelspec import install
    prefix = tmp_path_factory.mktemp("jupyter-prefix")
    install(kernel_name="python3", prefix=str(prefix))   # argv: this sys.executable
    paths = [str(prefix / "share" / "jupyter")] + \
        [p for p in os.environ.get("JUPYTER_PATH", "").split(os.pathsep) if p]
    mp.setenv("JUPYTER_PATH", os.pathsep.join(paths))
    assert _python3_spec_runs_this_interpreter()
    yield "python3"
    mp.undo()


# --------------------------------------------------------------------------- helpers
WHICH_MMCTL = "import mmctl, pathlib; print('mmctl from', pathlib.Path(mmctl.__file__).parent)"


def run_notebook(name: str, workdir: Path, kernel: str):
    nb = nbformat.read(NB_DIR / name, as_version=4)
    nb.cells.append(nbformat.v4.new_code_cell(WHICH_MMCTL, id="which-mmctl"))
    client = nbclient.NotebookClient(nb, kernel_name=kernel, timeout=CELL_TIMEOUT,
                                     startup_timeout=STARTUP_TIMEOUT,
                                     resources={"metadata": {"path": str(workdir)}})
    client.execute()        # raises CellExecutionError (with the traceback) on any error
    assert stdout(cell(nb, "which-mmctl")).strip() == f"mmctl from {ROOT / 'mmctl'}"
    return nb


def cell(nb, cell_id: str):
    for c in nb.cells:
        if c.get("id") == cell_id:
            return c
    raise AssertionError(f"no cell with id {cell_id!r}")


def stdout(c) -> str:
    return "".join(o.get("text", "") for o in c.outputs
                   if o.output_type == "stream" and o.get("name") == "stdout")


def data_outputs(c, mime: str) -> list:
    return [o.data[mime] for o in c.outputs if "data" in o and mime in o.data]


def pngs(c) -> list[bytes]:
    images = [base64.b64decode(d) for d in data_outputs(c, "image/png")]
    for img in images:
        assert img.startswith(PNG_MAGIC) and len(img) > 5000, "not a (non-trivial) PNG"
    return images


# --------------------------------------------------------------------------- tests
def test_committed_notebooks_are_generated_and_executed():
    spec = importlib.util.spec_from_file_location("make_notebooks", NB_DIR / "make_notebooks.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    assert gen.main(["--check"]) == 0, "notebooks/*.ipynb cells differ from make_notebooks.py"
    assert sorted(gen.NOTEBOOKS) == sorted(p.name for p in NB_DIR.glob("*.ipynb"))
    for name in gen.NOTEBOOKS:
        path = NB_DIR / name
        assert path.stat().st_size < MAX_BYTES, f"{name}: {path.stat().st_size} bytes"
        nb = nbformat.read(path, as_version=4)
        nbformat.validate(nb)
        codes = [c for c in nb.cells if c.cell_type == "code"]
        counts = [c.execution_count for c in codes]
        assert counts == list(range(1, len(codes) + 1)), f"{name}: not executed in order"
        for c in codes:
            assert not [o for o in c.outputs if o.output_type == "error"], f"{name}: {c.id}"
        images = [img for c in codes for img in pngs(c)]
        assert images, f"{name}: no figure"


def test_01_model_validation(tmp_path, kernel_name):
    nb = run_notebook("01_model_validation.ipynb", tmp_path, kernel_name)
    out = stdout(cell(nb, "validation"))
    m = re.search(r"overall max abs error: (\S+) \(tolerance 1e-09\) (PASS|FAIL)", out)
    assert m, out
    err = float(m.group(1))
    assert math.isfinite(err) and err < 1e-9 and m.group(2) == "PASS", out
    for quantity in ("M", "Minv", "C", "G", "ddq"):
        assert re.search(rf"^\s+{quantity}\s+max abs error", out, re.M), quantity
    assert "PASS: max abs error" in stdout(cell(nb, "validate"))
    assert len(pngs(cell(nb, "plot-M"))) == 1


def test_02_paper_reproduction(tmp_path, kernel_name, monkeypatch):
    monkeypatch.setenv("MMCTL_NB_DURATION", str(DURATION_02))
    nb = run_notebook("02_paper_reproduction.ipynb", tmp_path, kernel_name)
    assert f"horizon here: {DURATION_02:g} s" in stdout(cell(nb, "scenario"))
    assert "status ok" in stdout(cell(nb, "run"))

    assert len(pngs(cell(nb, "figures"))) == 5          # Figures 5, 6, 7, 8, 9
    assert len(pngs(cell(nb, "graph"))) == 1            # Figure 3

    metrics = data_outputs(cell(nb, "metrics"), "application/json")
    assert len(metrics) == 1
    metrics = metrics[0]
    assert metrics["status"] == "ok" and metrics["partial"] is False
    assert metrics["scenario"] == "paper"
    assert metrics["t_end"] == pytest.approx(DURATION_02)
    assert metrics["samples"] == round(DURATION_02 / 0.01) + 1
    # 2 s ends before beta < 1 (t ~ 15.4 s): no sample was checked, so n/a (null), not 0
    assert metrics["envelope_violations"] is None
    assert metrics["envelope_violations_detail"]["samples_checked"] == 0
    assert all(math.isfinite(v) and v > 0 for v in metrics["per_joint"]["IAE"])

    folder = tmp_path / "results" / f"nb02_paper_{DURATION_02:g}s"
    assert json.loads((folder / "metrics.json").read_text()) == metrics
    for name in ("fig05_angle_tracking", "fig06_tracking_errors", "fig07_control_inputs",
                 "fig08_observer_errors", "fig09_critic_weights"):
        assert (folder / f"{name}.png").read_bytes().startswith(PNG_MAGIC), name

    widget = cell(nb, "widget")
    m = re.search(r"^widget run: 3 s of 3 arms in (\S+) s$", stdout(widget), re.M)
    assert m, stdout(widget)
    assert float(m.group(1)) < 1.0, stdout(widget)          # a slider move re-runs it
    assert len(pngs(widget)) == 1                           # the first rendering
    if importlib.util.find_spec("ipywidgets") is not None:  # the sliders' panel
        assert len(data_outputs(widget, "application/vnd.jupyter.widget-view+json")) == 1

    meshcat = cell(nb, "meshcat")
    if importlib.util.find_spec("mmctl.viz.meshcat_html") is None:
        assert "Meshcat view skipped" in stdout(meshcat)
        return
    frames = data_outputs(meshcat, "text/html")
    assert len(frames) == 1
    m = re.search(r'<iframe srcdoc="([^"]*)"', frames[0])
    assert m, frames[0][:200]
    page = (folder / "formation.html").read_text(encoding="utf-8")
    assert html.unescape(m.group(1)) == page           # the whole file, inline
    assert len(page) > 100_000                         # viewer script and scene inlined


def test_03_swap_an_arm(tmp_path, kernel_name, monkeypatch):
    monkeypatch.setenv("MMCTL_NB_DURATION", str(DURATION_03))
    nb = run_notebook("03_swap_an_arm.ipynb", tmp_path, kernel_name)
    assert (tmp_path / "my_3link.urdf").read_text() == \
        (ROOT / "examples" / "three_link.urdf").read_text()     # the example's generator
    out = stdout(cell(nb, "validate"))
    assert out.rstrip().endswith("PASS"), out
    for quantity in ("M", "C", "C_dq", "G"):
        assert re.search(rf"^\s+{quantity}\s+\S+\s+\S+\s+1e-09\s+ok", out, re.M), out
    assert "extends any-arm" in stdout(cell(nb, "scenario"))

    stack = stdout(cell(nb, "stack"))
    stacks = re.findall(r"^(paper|my-3link)\s+stack\s+(.+)$", stack, re.M)
    assert [s[0] for s in stacks] == ["paper", "my-3link"] and stacks[0][1] == stacks[1][1], stack
    assert "(4, 3)" in stack
    assert f"status ok: {DURATION_03:g} of {DURATION_03:g} s" in stdout(cell(nb, "run"))

    track = cell(nb, "tracking")
    assert len(pngs(track)) == 1
    m = re.search(r"initial (\S+) rad, final (\S+) rad at t = (\S+) s", stdout(track))
    assert m, stdout(track)
    initial, final, t_end = (float(x) for x in m.groups())
    assert math.isfinite(initial) and math.isfinite(final) and initial > 0
    assert final < 0.1 * initial, (initial, final)
    assert t_end == pytest.approx(DURATION_03)
    assert len(pngs(cell(nb, "fig06"))) == 1
    assert "envelope violations 0" in stdout(cell(nb, "fig06"))

    meshcat = cell(nb, "meshcat")
    frames = data_outputs(meshcat, "text/html")
    assert len(frames) == 1
    page = (tmp_path / "results" / f"nb03_my_3link_{DURATION_03:g}s" / "formation.html")
    if "live Meshcat view at" in stdout(meshcat):           # a server started
        m = re.search(r"live Meshcat view at (http://127\.0\.0\.1:\d+/static/) "
                      r"\((\d+) commands sent", stdout(meshcat))
        assert m and int(m.group(2)) > 10, stdout(meshcat)
        assert f'<iframe src="{m.group(1)}"' in frames[0]
        assert "Meshcat server stopped" in stdout(cell(nb, "close"))
    else:                                                   # the offline page instead
        assert "no live Meshcat server" in stdout(meshcat), stdout(meshcat)
        m = re.search(r'<iframe srcdoc="([^"]*)"', frames[0])
        assert m and html.unescape(m.group(1)) == page.read_text(encoding="utf-8")


def test_04_campaign(tmp_path, kernel_name, monkeypatch):
    pytest.importorskip("distributed")
    import pandas as pd
    monkeypatch.setenv("MMCTL_NB_DURATION", str(DURATION_04))
    nb = run_notebook("04_campaign.ipynb", tmp_path, kernel_name)
    assert f"12 runs of {DURATION_04:g} s: 3 (learner.lam) x 2 (compensation.k12) x 2 " \
           f"(initial.q)" in stdout(cell(nb, "campaign"))
    assert "Dask cluster: 2 workers" in stdout(cell(nb, "cluster"))
    assert re.search(r"^12 runs: 12 ok, 0 stopped, 0 failed", stdout(cell(nb, "run")), re.M)
    assert len(data_outputs(cell(nb, "run"), "text/html")) == 1         # the table
    assert len(pngs(cell(nb, "heatmap"))) == 1
    assert len(pngs(cell(nb, "ecdf"))) == 1
    assert "6 runs: 6 ok" in stdout(cell(nb, "faults"))
    assert len(pngs(cell(nb, "faults"))) == 1
    assert "# Campaign `gains`" in stdout(cell(nb, "report"))

    out = tmp_path / "results" / "nb04_gains"
    df = pd.read_parquet(out / "runs.parquet")
    assert len(df) == 12 and bool(df["ok"].all()) and (df["t_end"] == DURATION_04).all()
    assert sorted(set(df["learner.lam"])) == [5.0, 10.0, 20.0]
    for f in ("heatmap_learner_lam_x_compensation_k12.png", "montecarlo_ecdf.png",
              "report.md", "campaign.json", "COMPLETE"):
        assert (out / f).is_file(), f
    faults = pd.read_csv(tmp_path / "results" / "nb04_faults" / "runs.csv")
    assert sorted(zip(faults["fault.arm"], faults["fault.joint"])) == \
        [(a, j) for a in (1, 4, 7) for j in (1, 2)]
    assert (tmp_path / "results" / "nb04_faults" / "faults_arms_x_joints.png").is_file()


def test_05_your_own_loop(tmp_path, kernel_name, monkeypatch):
    pytest.importorskip("mujoco")
    monkeypatch.setenv("MMCTL_NB_DURATION", str(DURATION_05))
    nb = run_notebook("05_your_own_loop.ipynb", tmp_path, kernel_name)
    assert f"horizon here: {DURATION_05:g} s" in stdout(cell(nb, "scenario"))
    assert re.search(r"my loop on MuJoCo \(rigid\): 100 log periods, 2000 steps",
                     stdout(cell(nb, "loop"))), stdout(cell(nb, "loop"))
    compare = cell(nb, "compare")
    assert "simulate: status ok" in stdout(compare)
    m = re.search(r"max \|q_mine - q_simulate\| over the run: (\S+) rad", stdout(compare))
    assert m, stdout(compare)
    assert float(m.group(1)) < 1e-9, stdout(compare)        # the same closed loop
    assert len(pngs(compare)) == 1
    urdf = cell(nb, "urdf")
    m = re.search(r"max \|q_urdf - q_rigid\| over the run: (\S+) rad", stdout(urdf))
    assert m, stdout(urdf)
    gap = float(m.group(1))
    assert math.isfinite(gap) and 1e-6 < gap < 1.0, stdout(urdf)   # damping and friction act
    m = re.search(r"final tracking error: rigid (\S+) rad, urdf (\S+) rad", stdout(urdf))
    assert m and all(math.isfinite(float(x)) for x in m.groups()), stdout(urdf)
    assert len(pngs(urdf)) == 1


def test_06_networks(tmp_path, kernel_name, monkeypatch):
    monkeypatch.setenv("MMCTL_NB_DURATION", str(DURATION_06))
    nb = run_notebook("06_networks.ipynb", tmp_path, kernel_name)
    assert "ideal network: ok" in stdout(cell(nb, "scenario"))
    sweep = stdout(cell(nb, "sweep"))
    delay = [float(x) for x in re.findall(r"delay +\d+ ms: +ok +error (\S+) rad", sweep)]
    loss = [float(x) for x in re.findall(r"loss +[\d.]+ %: +ok +error (\S+) rad", sweep)]
    assert len(delay) == 5 and len(loss) == 5, sweep              # every run reached its end
    # more delay, more loss: a larger error (the held states lag more), strictly
    assert all(a < b for a, b in zip(delay, delay[1:])), delay
    assert all(a < b for a, b in zip(loss, loss[1:])), loss
    assert len(pngs(cell(nb, "sweep"))) == 1
    tl = stdout(cell(nb, "timeline"))
    m = re.search(r"(\d+) messages reached agent 2 from agent 1 in 0.5 s .*longest gap (\d+) ms",
                  tl)
    assert m, tl
    arrived, gap = int(m.group(1)), int(m.group(2))
    assert 35 <= arrived <= 50 and gap >= 10, tl          # 50 sent, 5 % lost; 10 ms apart
    assert len(pngs(cell(nb, "timeline"))) == 1
    real = stdout(cell(nb, "realistic"))
    a = float(re.search(r"realistic combination on any-arm: +ok, error after Ta (\S+)", real)[1])
    b = float(re.search(r"any-arm-networked.toml \(readings on\): ok, error after Ta (\S+)",
                        real)[1])
    assert b < a < 0.02, real                              # the readings help; both hold
