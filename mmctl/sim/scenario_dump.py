"""What ran: the fully resolved scenario as a TOML file, and the run's provenance.

:func:`dump_scenario` writes a :class:`~mmctl.sim.scenario.Scenario` as TOML with
every key of every section: the defaults written out, the component parameters in
their declaration order (each with its unit and one-line doc, :mod:`mmctl._params`),
and the values derived from the arms as the numbers they resolved to (``offset =
"mid_limits"`` becomes the vector; ``q = "leader"`` q_L(0); the default base row the
poses). Every result folder holds it as ``scenario.toml``; ``mmctl run
results/X/scenario.toml`` reruns the run bit for bit, and loading it gives the same
scenario (dumping that again gives the same text). Floats are written with ``repr``
(shortest round-trip form), so no bit is lost. TOML is written by hand (no new
dependency).

:func:`provenance` gives the versions of mmctl, Pinocchio, numpy, numba and Python,
and the git commit of the package's checkout when it is one (for ``meta.json``).
"""
from __future__ import annotations

import copy
import dataclasses
import functools
import json
import math
import os
import platform
import subprocess
from pathlib import Path
from typing import Any

import numpy as np

from .._params import declared
from .scenario import COMPONENTS, SECTIONS, Scenario, joint_vector

__all__ = ["dump_scenario", "resolve_arm_values", "provenance", "toml_value"]

#: plain sections in the order they are written (then the components and faults)
_ORDER = ("simulation", "formation", "graph", "leader", "initial", "disturbance",
          "feedforward", "observer", "qppc", "compensation", "actuators", "plant",
          "disturbance_observer")

_HEADER = """\
# The fully resolved scenario of a run (mmctl.sim.scenario_dump): every key, with the
# defaults written out and the values derived from the arms as the numbers they
# resolved to. `mmctl run scenario.toml` reruns it bit for bit.
"""


# ----------------------------------------------------------------------- TOML values
def _string(s: str) -> str:
    text = json.dumps(s, ensure_ascii=False)          # TOML basic-string escapes
    return "".join(c if c.isprintable() else f"\\u{ord(c):04x}" for c in text)


def toml_value(v: Any) -> str:
    """``v`` as a TOML value, in full (floats round-trip exactly)."""
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        f = float(v)
        if math.isnan(f):
            return "nan"
        if math.isinf(f):
            return "inf" if f > 0 else "-inf"
        return repr(f)
    if isinstance(v, np.ndarray):
        return toml_value(v.tolist())
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {v!r} ({type(v).__name__}) as TOML")


# --------------------------------------------------------------------- arm-derived
def resolve_arm_values(s: Scenario) -> dict:
    """The values of ``s`` that are derived from the arms, as numbers:
    ``{(section, key): value}`` for the words of ``[leader] offset`` and ``[initial] q,
    qhat`` and, when ``[formation] base_poses`` is not given, the default base row
    (and ``paper_gravity`` when it is not given: the models' default). Loads the arm
    models (one per distinct arm)."""
    from ..models.robot import load_arm
    from ..multiagent.leader import SinusoidLeader
    from .scenario import as_array
    from .system import default_base_poses
    f = s.formation
    loaded = {}
    for spec in f.arms:
        if spec not in loaded:
            loaded[spec] = load_arm(spec, locked_joints=f.locked_joints) if f.locked_joints \
                else load_arm(spec)
    arms = [loaded[spec] for spec in f.arms]
    arm0, N = arms[0], arms[0].nv
    out: dict = {}
    offset = joint_vector(s.leader.offset, N, "[leader] offset", arm0)
    if isinstance(s.leader.offset, str):
        out[("leader", "offset")] = offset
    qL0 = SinusoidLeader(as_array(s.leader.amplitude, N, "[leader] amplitude"),
                         s.leader.omega, offset)(0.0).q
    for k in ("q", "qhat"):
        v = getattr(s.initial, k)
        if isinstance(v, str):
            out[("initial", k)] = joint_vector(v, N, f"[initial] {k}", arm0, qL0)
    if f.base_poses is None:
        poses = default_base_poses(arms, f.spacing)
        out[("formation", "base_poses")] = [
            [float(x) for x in p.translation] + [0.0, 0.0, 0.0] for p in poses]
        for p in poses:                       # the default row: identity rotations
            assert np.array_equal(p.rotation, np.eye(3))
    if f.paper_gravity is None and N == 2:
        out[("formation", "paper_gravity")] = (9.8, 9.8)      # Formation's default
    return out


# -------------------------------------------------------------------------- writing
def _field_lines(obj, resolved: dict, section: str, skip=()) -> list[str]:
    """``key = value`` for every field of a section's dataclass (a declared parameter
    with its unit and doc as a comment); a None is written as a comment."""
    docs = {p.name: p for p in declared(obj)} if dataclasses.is_dataclass(obj) else {}
    lines = []
    for fl in dataclasses.fields(obj):
        if fl.name in skip:
            continue
        v = resolved.get((section, fl.name), getattr(obj, fl.name))
        p = docs.get(fl.name)
        note = ""
        if p is not None and (p.doc or p.unit):
            note = "  # " + "; ".join(x for x in (p.unit, p.doc) if x)
        if v is None:
            lines.append(f"# {fl.name}: unset (its default applies){note}")
        else:
            lines.append(f"{fl.name} = {toml_value(v)}{note}")
    return lines


def _params_of(cls, table: dict):
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in table.items()})


def _component_lines(s: Scenario, name: str) -> list[str]:
    registry, _, _ = COMPONENTS[name]
    comp = getattr(s, name)
    lines = [f"[{name}]", f"kind = {toml_value(comp.kind)}"]
    if name == "learner":
        opts = comp.options
        lines.append(f"basis = {toml_value(opts.get('basis', 'paper'))}")
        if opts.get("basis_options"):
            lines.append(f"basis_options = {toml_value(dict(opts['basis_options']))}")
        lines.append(f"effort = {toml_value(opts.get('effort', 'torque'))}")
    blocks = {comp.kind: comp.params}
    for kind, table in comp.options.get("alternatives", {}).items():
        if kind != comp.kind:
            blocks[kind] = _params_of(registry[kind], table)
    for kind, params in blocks.items():
        lines += ["", f"[{name}.{kind}]"] + _field_lines(params, {}, f"{name}.{kind}")
    return lines


def _fault_lines(f) -> list[str]:
    lines = ["[[faults]]"] + _field_lines(f, {}, "faults", skip=("arms", "joints"))
    for key in ("arms", "joints"):
        sel = getattr(f, key)
        if sel is None:
            v: Any = "all"
        elif sel and isinstance(sel[0], bool):
            v = [i + 1 for i, b in enumerate(sel) if b]
        else:
            v = [int(i) + 1 for i in sel]
        lines.append(f"{key} = {toml_value(v)}")
    return lines


def dump_scenario(s: Scenario, resolved: dict | None = None, *,
                  duration: float | None = None) -> str:
    """The TOML text of ``s``, fully resolved (see the module docstring); ``resolved``:
    the arm-derived values (default :func:`resolve_arm_values`); ``duration``: the
    horizon the run used when it overrode ``[simulation] duration`` (``--duration``),
    written in its place so that the file reruns that run."""
    res = resolve_arm_values(s) if resolved is None else resolved
    if duration is not None and float(duration) != s.simulation.duration:
        s = dataclasses.replace(s, simulation=dataclasses.replace(s.simulation,
                                                                  duration=float(duration)))
    out = [_HEADER, f"name = {toml_value(s.name)}", f"description = {toml_value(s.description)}"]
    for sec in _ORDER:
        obj = getattr(s, sec)
        out += ["", f"[{sec}]"] + _field_lines(obj, res, sec)
    for name in COMPONENTS:
        out += [""] + _component_lines(s, name)
    for f in s.faults:
        out += [""] + _fault_lines(f)
    if not s.faults:
        out += ["", "# [[faults]]: none"]
    assert set(_ORDER) == set(SECTIONS), "a section is missing from scenario_dump._ORDER"
    return "\n".join(out) + "\n"


# ------------------------------------------------------------------------ provenance
def _git_commit(root: Path) -> str | None:
    """``git rev-parse HEAD`` of ``root`` if ``root`` is the top of a git checkout
    (not merely inside some other repository), else None."""
    if not (root / ".git").exists():
        return None
    try:
        top = subprocess.run(["git", "-C", str(root), "rev-parse", "--show-toplevel", "HEAD"],
                             capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    lines = top.stdout.split()
    if top.returncode != 0 or len(lines) != 2:
        return None
    if os.path.realpath(lines[0]) != os.path.realpath(root):
        return None
    return lines[1]


def provenance() -> dict:
    """``{"versions": {mmctl, pin, numpy, numba, python}, "git_commit": ...}`` (the
    commit only when the package is a git checkout); computed once per process."""
    return copy.deepcopy(_provenance())


@functools.lru_cache(maxsize=1)
def _provenance() -> dict:
    from importlib import metadata
    import numba
    import pinocchio

    import mmctl

    def version(dist: str, fallback: str) -> str:
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            return fallback
    out = {"versions": {"mmctl": version("mmctl", getattr(mmctl, "__version__", "unknown")),
                        "pin": getattr(pinocchio, "__version__", version("pin", "unknown")),
                        "numpy": np.__version__, "numba": numba.__version__,
                        "python": platform.python_version()}}
    commit = _git_commit(Path(mmctl.__file__).resolve().parent.parent)
    if commit is not None:
        out["git_commit"] = commit
    return out
