"""Run a scenario and write its result folder (trajectory, metrics, figures, HTML).

A result folder is one run or nothing: :func:`save_result` writes every file into a
fresh staging folder and swaps it in at the end (:func:`mmctl._io.staged_dir`), so a
folder holding ``COMPLETE`` holds exactly one run's files. The output folder is
checked (:func:`mmctl._io.check_out_dir`) and the run's size bounded before the
simulation starts.
"""
from __future__ import annotations

from pathlib import Path

from .._io import (atomic_save_npz, atomic_write_json, atomic_write_text, check_out_dir,
                  staged_dir)
from ..errors import MmctlError, ScenarioError
from ..models.table2 import TABLE2
from ..sim.engine import SimulationResult, System, simulate
from ..sim.scenario import Scenario, check_dof, horizon_steps
from ..sim.scenario_dump import dump_scenario, provenance
from .metrics import compute_metrics


def default_out_dir(scenario: Scenario) -> Path:
    return Path("results") / scenario.name


def save_result(res: SimulationResult, out_dir: Path, *, figures: bool = True,
                html: bool = False, force: bool = False) -> dict:
    """Write ``res`` into ``out_dir`` as one unit (staged folder, swapped in at the
    end): ``trajectory.npz``, ``scenario.toml`` (the fully resolved scenario,
    :mod:`mmctl.sim.scenario_dump`), ``meta.json`` (with the versions and git commit,
    :func:`~mmctl.sim.scenario_dump.provenance`), ``metrics.json``, figures; returns
    the metrics dict. ``force``: replace a folder holding files mmctl
    did not write."""
    meta = {**res.meta, **provenance()}
    metrics = res.metrics or compute_metrics(res.traj, meta, Ta=res.scenario.qppc.Ta,
                                             integrals=res.integrals)
    scenario_toml = dump_scenario(res.scenario, duration=res.meta.get("duration"))
    with staged_dir(out_dir, force=force) as out:
        atomic_save_npz(out / "trajectory.npz", res.traj)
        atomic_write_text(out / "scenario.toml", scenario_toml)
        atomic_write_json(out / "meta.json", meta)
        atomic_write_json(out / "metrics.json", metrics)
        if figures and len(res.traj.get("t", ())) > 1:
            from .figures import save_run_figures
            save_run_figures(res.traj, meta, out)
        if html and len(res.traj.get("t", ())) > 1:
            import sys
            import warnings

            from ..viz.meshcat_html import render_run_html
            from ..viz.meshcat_scene import ViewWarning
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", ViewWarning)
                render_run_html(out, out / "formation.html")
            for w in caught:       # one line each (links drawn as their skeleton)
                if issubclass(w.category, ViewWarning):
                    print(f"mmctl: warning: {w.message}", file=sys.stderr)
                else:  # pragma: no cover - someone else's warning: pass it on
                    warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return metrics


def build_system(scenario: Scenario) -> System:
    """The scenario's :class:`System`, after checking the per-joint vectors against the
    arms' joint count (known only once a URDF / example-robot-data model is loaded);
    errors name the scenario file and key."""
    arms = scenario.formation.arms
    if not all(a in TABLE2 for a in arms):
        from ..models.robot import load_arm
        lock = scenario.formation.locked_joints
        try:
            nv = {spec: (load_arm(spec, locked_joints=lock) if lock else load_arm(spec)).nv
                  for spec in dict.fromkeys(arms)}
        except MmctlError as exc:
            raise type(exc)(f"{scenario.source}: [formation] arms: {exc}") from None
        for k, spec in enumerate(arms, start=1):
            if nv[spec] != nv[arms[0]]:
                raise ScenarioError(
                    f"{scenario.source}: [formation] arms[{k}] = \"{spec}\" has {nv[spec]} "
                    f"joints, arms[1] = \"{arms[0]}\" has {nv[arms[0]]}: every arm needs the "
                    f"same number of joints")
        check_dof(scenario, nv[arms[0]])
    try:
        return System(scenario)
    except ScenarioError as exc:
        msg = str(exc)
        raise ScenarioError(msg if msg.startswith(scenario.source) else
                            f"{scenario.source}: {msg}") from None
    except MmctlError as exc:
        raise type(exc)(f"{scenario.source}: {exc}") from None


def run_and_save(scenario: Scenario, out_dir: Path | None = None, *,
                 duration: float | None = None, progress: bool | None = None,
                 figures: bool = True, html: bool = False,
                 force: bool = False) -> tuple[SimulationResult, dict, Path]:
    """Check the output folder and the horizon, simulate ``scenario`` and save it;
    returns (result, metrics, folder)."""
    out = check_out_dir(out_dir if out_dir is not None else default_out_dir(scenario),
                        force=force)
    if duration is not None:
        horizon_steps(scenario, duration)
    system = build_system(scenario)
    res = simulate(scenario, duration=duration, progress=progress, system=system)
    metrics = save_result(res, out, figures=figures, html=html, force=force)
    return res, metrics, out
