"""A run's result: the validated :class:`SimulationResult` type, the one loader of a
result folder (:func:`load_result`), and atomic result folders.

**SimulationResult** (in the spirit of python-control's ``TimeResponseData``): on
construction it checks every array's name and shape against :data:`TRAJ_SHAPES` /
:data:`INTEGRAL_SHAPES` (the list in ``docs/architecture.md``) and raises
:class:`ResultError` naming the array, its shape and the expected one. Dimensions:
``T`` = len(t); ``N`` = ``meta["dof"]``; ``n`` = every follower arm (``meta["n"]``,
else ``len(meta["arms"])``); the arm axis of the logged ``(T, n, N)`` arrays is
``len(meta["log_arms"])`` when the run logged only some arms (``meta["log_arms"]``:
**1-based** arm numbers, as in a scenario file, unique); the integrals always cover
all n arms; ``K`` (basis size, ``theta``'s last axis) is taken from the data. An
engine result (``scenario`` given) must hold every name; a loaded one (``scenario``
None) may hold a subset, but always ``t``.

**load_result(folder)** reads ``meta.json``, ``trajectory.npz`` and (if present)
``metrics.json`` into a SimulationResult with ``scenario=None``, ``integrals={}`` (the
folder keeps the integrals inside ``metrics.json``: ``result.metrics["per_arm"]``),
``status``/``wall_time_s`` from meta.json, ``error=None``, ``folder`` set and
``metrics`` the parsed metrics.json (``{}`` if absent) -- the same dict ``simulate``
puts into its result's ``metrics``. JSON is read back with
:func:`mmctl._io.from_jsonable` (``"inf"`` -> inf), the converter pair every JSON file
of mmctl uses. Every problem is one :class:`ResultFolderError` line naming the file.

**Atomic result folders.**

Every file is written to a temporary name in the target folder and moved into place
with :func:`os.replace`, so an interrupted run leaves either the previous complete
file or nothing, never a half-written one. The marker file ``COMPLETE`` is removed
before a new write starts and created last, so a folder holding ``COMPLETE`` holds a
whole result. Partial (stopped) runs are written too, with ``"partial": true`` and
their ``status`` in ``meta.json`` and ``metrics.json``.
"""
from __future__ import annotations

import contextlib
import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .._checks import MAX_JSON_DEPTH, json_depth, npz_size_problem
from .._io import (atomic_save_npz, atomic_write_bytes, atomic_write_json,  # noqa: F401
                   atomic_write_text, from_jsonable)
from ..errors import MmctlError, SimulationError

if TYPE_CHECKING:  # pragma: no cover
    from .scenario import Scenario

__all__ = ["SimulationResult", "load_result", "ResultError", "ResultFolderError",
           "TRAJ_SHAPES", "INTEGRAL_SHAPES", "logged_arm_indices",
           "begin", "finish", "is_complete", "MARKER"]

MARKER = "COMPLETE"
#: largest meta.json / metrics.json read back (a run writes a few kB)
MAX_JSON_BYTES = 64 * 2**20


def begin(out_dir: Path) -> Path:
    """Prepare a result folder for writing: create it and drop the ``COMPLETE`` marker."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with contextlib.suppress(FileNotFoundError):
        (out / MARKER).unlink()
    return out


def finish(out_dir: Path) -> None:
    atomic_write_text(Path(out_dir) / MARKER, "")


def is_complete(out_dir: Path) -> bool:
    return (Path(out_dir) / MARKER).is_file()


# --------------------------------------------------------------------------- the result type
class ResultError(MmctlError, ValueError):
    """A run's arrays do not have the documented names or shapes."""


class ResultFolderError(ResultError):
    """A result folder (``meta.json`` + ``trajectory.npz``) is missing or malformed."""


_TNN = ("T", "n", "N")
#: every logged array of a run and its axes (``n``: the logged arms, see module docstring)
TRAJ_SHAPES: dict[str, tuple[str, ...]] = {
    "t": ("T",),
    **{k: _TNN for k in ("q", "dq", "qhat", "v", "h", "E", "e", "sigma", "tau_h", "tau_cmd",
                         "tau_applied", "gamma1", "gamma2")},
    "theta": ("T", "n", "N", "K"),
    "beta": ("T",), "envelope": ("T",),
    "q_L": ("T", "N"), "v_0": ("T", "N"), "h_0": ("T", "N"),
}
#: the engine's full-rate accumulators, per arm (all n arms) and joint
INTEGRAL_SHAPES: dict[str, tuple[str, ...]] = {
    k: ("n_all", "N") for k in ("IAE", "ITAE", "ISV", "ISV_feedback", "tau_reversals_per_s",
                                "max_abs_E_after_Ta", "max_abs_tracking_error_after_Ta",
                                "peak_abs_tau", "peak_abs_tau_after_Ta")}
#: what an engine result must hold besides every name of TRAJ_SHAPES
_ENGINE_INTEGRALS = ("IAE", "ITAE", "ISV")


def _arm_count(meta: Mapping, scenario) -> int | None:
    if isinstance(meta.get("n"), int) and not isinstance(meta.get("n"), bool):
        return int(meta["n"])
    if isinstance(meta.get("arms"), list):
        return len(meta["arms"])
    if scenario is not None:
        return len(scenario.formation.arms)
    return None


def logged_arm_indices(meta: Mapping, n: int | None = None) -> np.ndarray | None:
    """0-based indices of the arms a run logged (``meta["log_arms"]``, 1-based), or
    None when every arm was logged. ``n`` (all arms) bounds the numbers if given."""
    sel = meta.get("log_arms")
    if sel is None:
        return None
    if not isinstance(sel, (list, tuple)) or not sel or not all(
            isinstance(a, (int, np.integer)) and not isinstance(a, bool) for a in sel):
        raise ResultError(f"meta['log_arms'] must be a non-empty list of 1-based arm numbers, "
                          f"got {sel!r}")
    idx = np.asarray(sel, dtype=int) - 1
    if len(set(idx.tolist())) != idx.size or idx.min() < 0 or (n is not None and idx.max() >= n):
        raise ResultError(f"meta['log_arms'] = {list(sel)!r}: expected distinct arm numbers in "
                          f"1..{n if n is not None else 'n'}")
    return idx


def _check_arrays(arrays: Mapping, shapes: Mapping[str, tuple[str, ...]], dims: dict,
                  where: str, what: str, err) -> dict[str, np.ndarray]:
    out = {}
    for name, value in arrays.items():
        if name not in shapes:
            raise err(f"{where}: unknown {what} {name!r} (known: {', '.join(shapes)})")
        a = np.asarray(value)
        if a.dtype.kind not in "fiu":
            raise err(f"{where}: {name} must hold real numbers (floats), got dtype {a.dtype}")
        axes = shapes[name]
        ok = a.ndim == len(axes)
        if ok:
            for ax, size in zip(axes, a.shape):
                if dims.get(ax) is None:
                    dims[ax] = int(size)
                elif dims[ax] != size:
                    ok = False
        if not ok:
            want = ", ".join(f"{ax}={dims[ax]}" if dims.get(ax) is not None else ax for ax in axes)
            raise err(f"{where}: {name} must have shape ({want}), got {a.shape}")
        out[name] = a
    return out


@dataclass
class SimulationResult:
    """What a run produced, with its arrays checked on construction (module docstring).

    ``scenario``: the :class:`~mmctl.sim.scenario.Scenario` run (None for a result
    loaded from disk); ``traj``: the logged arrays (:data:`TRAJ_SHAPES`); ``integrals``:
    the full-rate accumulators (:data:`INTEGRAL_SHAPES`; ``{}`` when loaded);
    ``meta``: the meta.json dict; ``status``: "ok" or why the run stopped;
    ``wall_time_s``; ``error``: the :class:`~mmctl.errors.SimulationError` of a stop
    (None when loaded); ``folder``: where it was loaded from; ``metrics``: the run's
    metrics, the dict ``metrics.json`` holds (filled by ``simulate``, read back by
    :func:`load_result`; :mod:`mmctl.sim.metrics`).

    Arms are numbered from 1 in the public API, as in a scenario file:
    :attr:`logged_arm_ids` (``meta["log_arms"]``, the metrics, :meth:`to_dataframe`).
    :attr:`logged_arms` is the same list 0-based, for numpy indexing only."""

    scenario: "Scenario | None"
    traj: dict
    integrals: dict
    meta: dict
    status: str = "ok"
    wall_time_s: float = 0.0
    error: SimulationError | None = field(default=None, repr=False)
    folder: Path | None = field(default=None, repr=False)
    metrics: dict = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        where = (f"{self.folder / 'trajectory.npz'}" if self.folder is not None
                 else "SimulationResult")
        err = ResultFolderError if self.folder is not None else ResultError
        if not isinstance(self.meta, Mapping):
            raise err(f"{where}: meta must be a dict, got {type(self.meta).__name__}")
        if not isinstance(self.status, str):
            raise err(f"{where}: status must be a string, got {self.status!r}")
        for name, d in (("traj", self.traj), ("integrals", self.integrals)):
            if not isinstance(d, Mapping):
                raise err(f"{where}: {name} must be a dict of arrays, got {type(d).__name__}")
        if "t" not in self.traj:
            raise err(f"{where}: no 't' array")
        if self.scenario is not None:
            missing = [k for k in TRAJ_SHAPES if k not in self.traj] + \
                [k for k in _ENGINE_INTEGRALS if k not in self.integrals]
            if missing:
                raise err(f"{where}: missing {', '.join(missing)}")
        n_all = _arm_count(self.meta, self.scenario)
        try:
            sel = logged_arm_indices(self.meta, n_all)
        except ResultError as exc:
            raise err(f"{where}: {exc}") from None
        N = self.meta.get("dof")
        dims = {"n_all": n_all, "n": (len(sel) if sel is not None else n_all),
                "N": int(N) if isinstance(N, (int, np.integer)) and not isinstance(N, bool) else None}
        self.traj = _check_arrays(self.traj, TRAJ_SHAPES, dims, where, "trajectory array", err)
        _check_time(self.traj["t"], where, err)
        self.integrals = _check_arrays(self.integrals, INTEGRAL_SHAPES, dims, where, "integral",
                                       err)

    # ------------------------------------------------------------------ views
    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def T(self) -> int:
        """Number of logged samples."""
        return int(self.traj["t"].shape[0])

    @property
    def t_end(self) -> float | None:
        """The simulated time reached (``meta["t_end"]``, else the last logged t)."""
        t = self.meta.get("t_end")
        if isinstance(t, (int, float)):
            return float(t)
        return float(self.traj["t"][-1]) if self.T else None

    def __repr__(self) -> str:
        name = (self.scenario.name if self.scenario is not None
                else self.meta.get("scenario", "?"))
        status = self.status if len(self.status) <= 60 else self.status[:57] + "..."
        groups: dict[tuple, list[str]] = {}
        for k, a in self.traj.items():
            groups.setdefault(tuple(a.shape), []).append(k)
        shapes = ", ".join(
            f"{ks[0]} {shape}" if len(ks) == 1 else f"{len(ks)} arrays {shape}"
            for shape, ks in groups.items())
        t_end = self.t_end
        where = f", folder={str(self.folder)!r}" if self.folder is not None else ""
        return (f"SimulationResult(scenario={name!r}, status={status!r}, "
                f"t_end={t_end if t_end is None else round(t_end, 6)}, "
                f"arms={len(self.logged_arms)} logged, dof={self.meta.get('dof')}, "
                f"traj: {shapes}; metrics: {len(self.metrics)} keys{where})")

    @property
    def logged_arm_ids(self) -> np.ndarray:
        """1-based numbers of the arms the (T, n, N) arrays hold, in the order of their
        arm axis (``meta["log_arms"]``; every arm when the run logged them all)."""
        return self.logged_arms + 1

    @property
    def logged_arms(self) -> np.ndarray:
        """**0-based** positions of the arms the (T, n, N) arrays hold (all arms if not
        a subset), for indexing per-arm arrays (``res.integrals["IAE"][res.logged_arms]``);
        the arm numbers a user sees are :attr:`logged_arm_ids` (1-based)."""
        sel = logged_arm_indices(self.meta)
        if sel is not None:
            return sel
        for k, a in self.traj.items():
            if TRAJ_SHAPES[k][:2] == ("T", "n"):
                return np.arange(a.shape[1])
        return np.arange(_arm_count(self.meta, self.scenario) or 0)

    def to_dataframe(self, signals: Iterable[str] | None = None):
        """The logged arrays as one long pandas DataFrame with the columns ``t``,
        ``arm``, ``joint``, ``signal``, ``value``: one row per sample, arm, joint and
        signal. ``arm`` and ``joint`` are 1-based, as in a scenario file; the leader's
        signals (``q_L``, ``v_0``, ``h_0``) have ``arm = 0`` (the paper's agent 0) and
        the scalar ones (``beta``, ``envelope``) ``arm = joint = 0``; the critic
        weights ``theta`` (T, n, N, K) are the signals ``theta_1`` .. ``theta_K``.
        ``signals``: the names to keep (default: every logged array). The paper run
        logs about 6.4 million rows; pick the signals you need."""
        import pandas as pd
        names = [k for k in self.traj if k != "t"]
        known = names + [f"theta_{k + 1}" for k in range(self.traj["theta"].shape[-1])] \
            if "theta" in self.traj else names
        if signals is None:
            wanted = None
        else:
            wanted = [signals] if isinstance(signals, str) else list(signals)
            bad = [w for w in wanted if w not in known]
            if bad:
                raise ResultError(f"to_dataframe: unknown signal {bad[0]!r} (logged: "
                                  f"{', '.join(names)}; theta_k for one critic weight)")
        t = np.asarray(self.traj["t"], dtype=float)
        ids = self.logged_arm_ids.astype(np.int64)
        cols: dict[str, list] = {"t": [], "arm": [], "joint": [], "signal": [], "value": []}
        labels: list[str] = []

        def add(label: str, a: np.ndarray) -> None:
            if wanted is not None and label not in wanted and not (
                    label.startswith("theta_") and "theta" in wanted):
                return
            a = np.asarray(a, dtype=float)
            T = a.shape[0]
            if a.ndim == 3:
                n, N = a.shape[1:]
                arm = np.tile(np.repeat(ids[:n], N), T)
                joint = np.tile(np.arange(1, N + 1), T * n)
            elif a.ndim == 2:
                N = a.shape[1]
                arm = np.zeros(T * N, dtype=np.int64)
                joint = np.tile(np.arange(1, N + 1), T)
            else:
                arm = joint = np.zeros(T, dtype=np.int64)
            size = a.size
            cols["t"].append(np.repeat(t, size // T if T else 0))
            cols["arm"].append(arm)
            cols["joint"].append(joint.astype(np.int64))
            cols["signal"].append(np.full(size, len(labels), dtype=np.int32))
            cols["value"].append(a.reshape(-1))
            labels.append(label)

        for k in names:
            a = self.traj[k]
            if k == "theta":
                for j in range(a.shape[-1]):
                    add(f"theta_{j + 1}", a[..., j])
            else:
                add(k, a)
        cat = lambda parts, dt: np.concatenate(parts) if parts else np.zeros(0, dt)  # noqa: E731
        return pd.DataFrame({
            "t": cat(cols["t"], float), "arm": cat(cols["arm"], np.int64),
            "joint": cat(cols["joint"], np.int64),
            "signal": pd.Categorical.from_codes(cat(cols["signal"], np.int32),
                                                categories=labels or ["-"]),
            "value": cat(cols["value"], float)})

    def require(self, *names: str) -> SimulationResult:
        """Raise :class:`ResultFolderError`/:class:`ResultError` unless every named
        trajectory array is present; returns self."""
        missing = [k for k in names if k not in self.traj]
        if missing:
            where = (f"{self.folder / 'trajectory.npz'}" if self.folder is not None
                     else "SimulationResult")
            err = ResultFolderError if self.folder is not None else ResultError
            raise err(f"{where} has no {', '.join(repr(k) for k in missing)} array"
                      + ("s" if len(missing) > 1 else ""))
        return self


def _check_time(t: np.ndarray, where: str, err) -> None:
    """``t``: finite and strictly increasing; only a stopped run's last samples may be
    non-finite (the log after the stop)."""
    if t.size == 0:
        return
    tf = t.astype(float)
    fin = np.isfinite(tf)
    if not fin.any():
        raise err(f"{where}: t has no finite value (all {t.size} samples are nan or inf)")
    last = int(np.flatnonzero(fin)[-1])
    if not fin[:last + 1].all():
        k = int(np.flatnonzero(~fin[:last + 1])[0])
        raise err(f"{where}: t[{k + 1}] = {tf[k]}: non-finite before the last finite sample "
                  f"(t[{last + 1}] = {tf[last]:g}); t must be finite")
    bad = np.flatnonzero(np.diff(tf[:last + 1]) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise err(f"{where}: t must be strictly increasing, but t[{k + 1}] = {tf[k]:g} s "
                  f"follows t[{k}] = {tf[k - 1]:g} s (1-based samples)")


def _read_json_file(path: Path) -> Any:
    """A JSON file of a result folder, parsed and bounded (depth, the inf strings)."""
    try:
        size = path.stat().st_size
        if size > MAX_JSON_BYTES:
            raise ResultFolderError(f"{path}: {size:,} bytes, more than the limit of "
                                    f"{MAX_JSON_BYTES:,} for a result's JSON file")
        obj = json.loads(path.read_text(encoding="utf-8"))
    except RecursionError:
        raise ResultFolderError(f"{path}: nested too deeply (at most {MAX_JSON_DEPTH} "
                                f"levels)") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ResultFolderError(f"{path} is not valid JSON: {' '.join(str(exc).split())}") \
            from None
    depth = json_depth(obj)
    if depth > MAX_JSON_DEPTH:
        raise ResultFolderError(f"{path}: nested {depth} levels deep, at most "
                                f"{MAX_JSON_DEPTH}")
    return from_jsonable(obj)


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _finite_numbers(v) -> bool:
    return isinstance(v, list) and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                       and math.isfinite(x) for x in v)


#: the keys of meta.json that a reader relies on, and the check of each value
_META_CHECKS = {
    "arms": (lambda v: isinstance(v, list) and bool(v) and all(
        isinstance(a, str) and a.strip() for a in v), "a non-empty list of arm names"),
    "base_poses": (lambda v: isinstance(v, list) and all(
        _finite_numbers(p) and len(p) in (3, 6) for p in v),
        "a list of base poses [x, y, z, roll, pitch, yaw] (finite numbers)"),
    "locked_joints": (lambda v: v is None or (isinstance(v, list) and all(
        isinstance(j, str) for j in v)), "a list of joint names"),
    "dof": (lambda v: _is_int(v) and 1 <= v <= 10_000, "an integer in 1..10000"),
    "n": (lambda v: _is_int(v) and 1 <= v <= 10_000_000, "an integer >= 1"),
    "status": (lambda v: isinstance(v, str), "a string"),
    "scenario": (lambda v: isinstance(v, str), "a string"),
    "partial": (lambda v: isinstance(v, bool), "true or false"),
    "t_end": (lambda v: v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)
                                      and math.isfinite(v)), "a finite number"),
    "wall_time_s": (lambda v: v is None or (isinstance(v, (int, float))
                                            and not isinstance(v, bool)), "a number"),
}


def check_meta(meta: dict, path: Path) -> None:
    """The value types of ``meta.json`` (:data:`_META_CHECKS`), one line naming the
    file, the key and the value; ``arms`` and ``base_poses`` of one length."""
    for key, (ok, what) in _META_CHECKS.items():
        if key in meta and not ok(meta[key]):
            raise ResultFolderError(f"{path}: {key} = {_short(meta[key])}: must be {what}")
    arms, poses = meta.get("arms"), meta.get("base_poses")
    if isinstance(arms, list) and isinstance(poses, list) and len(arms) != len(poses):
        raise ResultFolderError(f"{path}: arms lists {len(arms)} arms but base_poses "
                                f"{len(poses)} poses (one per arm)")
    if isinstance(arms, list) and _is_int(meta.get("n")) and meta["n"] != len(arms):
        raise ResultFolderError(f"{path}: n = {meta['n']} but arms lists {len(arms)} arms")


def _short(v) -> str:
    text = json.dumps(v, default=repr)
    return text if len(text) <= 80 else text[:60] + f"... ({len(text)} characters)"


def load_result(folder, *, require: Iterable[str] = ("t",)) -> SimulationResult:
    """The one loader of a result folder (module docstring): a
    :class:`SimulationResult` with ``scenario=None``, checked on construction, plus
    the trajectory arrays named in ``require``. Raises :class:`ResultFolderError`
    (an :class:`~mmctl.errors.MmctlError`) with one line naming the file."""
    d = Path(folder)
    if not d.exists():
        raise ResultFolderError(f"result folder {d} does not exist")
    if not d.is_dir():
        raise ResultFolderError(f"{d} is not a folder (expected a result folder holding "
                                f"meta.json and trajectory.npz)")
    for f in ("meta.json", "trajectory.npz"):
        if not (d / f).is_file():
            raise ResultFolderError(f"{d / f} is missing: {d} is not a complete result folder")
    meta = _read_json_file(d / "meta.json")
    if not isinstance(meta, dict):
        raise ResultFolderError(f"{d / 'meta.json'} must hold a JSON object")
    check_meta(meta, d / "meta.json")
    metrics = {}
    if (d / "metrics.json").is_file():
        metrics = _read_json_file(d / "metrics.json")
        if not isinstance(metrics, dict):
            raise ResultFolderError(f"{d / 'metrics.json'} must hold a JSON object")
    problem = npz_size_problem(d / "trajectory.npz")
    if problem:
        raise ResultFolderError(problem)
    try:
        with np.load(d / "trajectory.npz", allow_pickle=False) as z:
            traj = {k: np.asarray(z[k]) for k in z.files}
    except Exception as exc:  # zipfile / pickle / OS errors
        raise ResultFolderError(f"{d / 'trajectory.npz'} cannot be read: {exc}") from None
    status = meta.get("status", "ok")
    wall = meta.get("wall_time_s")
    res = SimulationResult(scenario=None, traj=traj, integrals={}, meta=meta,
                           status=status if isinstance(status, str) else str(status),
                           wall_time_s=float(wall) if isinstance(wall, (int, float))
                           and math.isfinite(wall) else 0.0,
                           folder=d, metrics=metrics)
    return res.require(*require)
