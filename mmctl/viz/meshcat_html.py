"""A saved run folder as one self-contained, offline Meshcat HTML file.

:func:`render_run_html` reads a result folder (``meta.json``: ``arms``,
``base_poses``, optional ``locked_joints`` / ``log_arms``; ``trajectory.npz``: ``t``,
``q``, ``q_L``), picks the animation's frames (:func:`select_frames`: the logged
samples nearest to ``fps`` frames per second of run time) or one snapshot, leaves out
non-finite samples at the end of a stopped run, thins a large logged set to
:data:`MAX_VIEW_ARMS` drawn arms, labels the arms with their follower ids and names,
draws ``meta["graph"]`` between the bases (not when thinned), and writes the scene of
:func:`mmctl.viz.meshcat_scene.formation_scene_html` atomically.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .._io import atomic_write_text
from .._checks import MAX_VIEW_FRAMES, path_problem, shown
from ..errors import ModelError, ParameterError
from ..sim.results import ResultFolderError, SimulationResult, load_result
from .meshcat_scene import formation_scene_html
from .page import (RecordingWindow, html_remote_urls, read_scene_commands,  # noqa: F401 (API)
                   recording_visualizer)

__all__ = [
    "RecordingWindow",
    "ResultFolderError",
    "recording_visualizer",
    "formation_scene_html",
    "render_run_html",
    "select_frames",
    "read_scene_commands",
    "html_remote_urls",
    "default_output",
    "MAX_FPS",
]

#: largest accepted --fps (more is never useful for a browser animation)
MAX_FPS = 240.0


def select_frames(t: np.ndarray, fps: float, max_frames: int | None = None) -> np.ndarray:
    """Indices of the logged samples to use as animation frames: the sample nearest to
    each ``t0 + k / fps`` (no more frames than logged samples), first and last included."""
    t = np.asarray(t, dtype=float)
    if t.size == 0:
        return np.zeros(0, dtype=int)
    if t.size == 1:
        return np.zeros(1, dtype=int)
    duration = float(t[-1] - t[0])
    if max_frames is None:
        count = frame_count(duration, fps)
    else:
        c = duration * fps
        count = int(max_frames) if not math.isfinite(c) or c >= max_frames else \
            int(math.floor(c + 1e-9)) + 1
        count = max(2, min(count, int(max_frames)))
    targets = t[0] + np.arange(count) / fps if max_frames is None or count < max_frames \
        else np.linspace(t[0], t[-1], count)
    idx = np.clip(np.searchsorted(t, targets), 1, t.size - 1)
    left_closer = (targets - t[idx - 1]) <= (t[idx] - targets)
    idx = np.where(left_closer, idx - 1, idx)
    idx = np.unique(np.concatenate([[0], idx, [t.size - 1]]))
    return idx


def frame_count(duration: float, fps: float) -> int:
    """Frames of an animation of ``duration`` s at ``fps``, checked against
    :data:`~mmctl._checks.MAX_VIEW_FRAMES` before anything is allocated."""
    count = duration * fps + 1
    if not math.isfinite(count) or count > MAX_VIEW_FRAMES:
        raise ParameterError(f"the run spans {duration:.6g} s: at --fps {fps:g} that is "
                             f"{count:.3g} frames, more than the limit of "
                             f"{MAX_VIEW_FRAMES:,} (lower --fps, or use --snapshot T)")
    return int(math.floor(duration * fps + 1e-9)) + 1


def _check_fps(fps) -> float:
    try:
        fps = float(fps)
    except (TypeError, ValueError):
        raise ParameterError(f"fps must be a number, got {fps!r}") from None
    if not math.isfinite(fps) or fps <= 0 or fps > MAX_FPS:
        raise ParameterError(f"fps must be in (0, {MAX_FPS:g}], got {fps:g}")
    return fps


def _viewer_run(result_dir) -> SimulationResult:
    """The run of a result folder (:func:`mmctl.sim.results.load_result`) with what the
    viewer needs checked: ``t`` (non-empty) and ``q`` arrays, and ``arms`` /
    ``base_poses`` in meta.json, one pose per arm. With ``meta["log_arms"]`` the
    logged arms are drawn."""
    raw = str(result_dir)
    problem = path_problem(raw)
    if problem:
        raise ResultFolderError(f"result folder {shown(raw)}: {problem}")
    res = load_result(result_dir, require=("t", "q"))
    d = Path(result_dir)
    meta = res.meta
    for key in ("arms", "base_poses"):
        if key not in meta:
            raise ResultFolderError(f"{d / 'meta.json'} has no {key!r}")
    if not isinstance(meta["base_poses"], list) or not isinstance(meta["arms"], list):
        raise ResultFolderError(f"{d / 'meta.json'}: arms and base_poses must be lists")
    n = len(meta["arms"])
    if len(meta["base_poses"]) != n:
        raise ResultFolderError(f"{d / 'meta.json'}: {n} arms but "
                                f"{len(meta['base_poses'])} base poses")
    if res.T == 0:
        raise ResultFolderError(f"{d / 'trajectory.npz'}: t must be a non-empty 1-D array, "
                                f"got shape {res.traj['t'].shape}")
    return res


def default_output(result_dir, snapshot_time: float | None = None) -> Path:
    d = Path(result_dir)
    if snapshot_time is None:
        return d / "formation.html"
    return d / f"formation_t{float(snapshot_time):g}s.html"


def _drawn_graph(graph, drawn: list[int], n: int) -> dict | None:
    """meta.json's graph restricted to the drawn arms; None when there is none, when it
    does not match the arms, or when the view thins the arms (a graph of a subset would
    show edges that do not exist and hide ones that do)."""
    if not isinstance(graph, dict) or "adjacency" not in graph or "pinned" not in graph:
        return None
    A = np.asarray(graph["adjacency"], dtype=float)
    b = np.asarray(graph["pinned"], dtype=float)
    if A.shape != (n, n) or b.shape != (n,) or len(drawn) != n:
        return None
    return {"adjacency": A[np.ix_(drawn, drawn)].tolist(), "pinned": b[drawn].tolist()}


#: the most arms one view draws: a larger logged set is thinned to this many, spread
#: from the first logged arm to the last (the file stays small and the page fluid)
MAX_VIEW_ARMS = 64


def render_run_html(result_dir, out=None, fps: float = 20, snapshot_time: float | None = None,
                    *, ghost: str = "first", max_frames: int | None = None,
                    compress: bool = True, max_arms: int = MAX_VIEW_ARMS) -> Path:
    """Write the Meshcat view of a saved run as one self-contained HTML file.

    Reads ``meta.json`` (``arms``, ``base_poses``) and ``trajectory.npz`` (``t``, ``q``,
    ``q_L``) of ``result_dir``. Without ``snapshot_time``: an animation of the whole run
    with the logged samples nearest to ``fps`` frames per second of run time. With it: a
    still scene at that time (must lie within the run). ``out`` defaults to
    ``RESULT_DIR/formation.html`` (``formation_t<T>s.html`` for a snapshot). The file
    is written atomically (temporary file in the same folder, then ``os.replace``).
    Returns the path written.
    """
    fps = _check_fps(fps)
    res = _viewer_run(result_dir)
    meta, traj = res.meta, res.traj
    arms_drawn = list(res.logged_arms)                 # 0-based; all arms unless log_arms
    cols = np.arange(len(arms_drawn))                  # their columns in the logged arrays
    thinned = ""
    if len(arms_drawn) > max_arms:
        cols = np.unique(np.round(np.linspace(0, len(arms_drawn) - 1, max_arms)).astype(int))
        thinned = f" ({cols.size} of {len(arms_drawn)} logged arms drawn)"
        arms_drawn = [arms_drawn[c] for c in cols]
    arm_specs = [meta["arms"][i] for i in arms_drawn]
    base_poses = [meta["base_poses"][i] for i in arms_drawn]
    t, q, qL = traj["t"].astype(float), traj["q"].astype(float)[:, cols], traj.get("q_L")
    # a run that stopped on a non-finite state logs NaN/inf at its end: show the rest
    finite = np.isfinite(t) & np.isfinite(q).all(axis=(1, 2))
    if qL is not None:
        qL = np.asarray(qL, dtype=float)
        finite &= np.isfinite(qL).all(axis=1)
    dropped = int((~finite).sum())
    if dropped:
        if not finite.any():
            raise ResultFolderError(f"{Path(result_dir) / 'trajectory.npz'}: no sample has "
                                    f"finite t, q and q_L")
        t, q = t[finite], q[finite]
        qL = None if qL is None else qL[finite]
    if snapshot_time is not None:
        try:
            ts = float(snapshot_time)
        except (TypeError, ValueError):
            raise ParameterError(f"snapshot time must be a number, got {snapshot_time!r}") \
                from None
        tol = 1e-9 * max(1.0, abs(float(t[-1])))
        if not math.isfinite(ts) or ts < t[0] - tol or ts > t[-1] + tol:
            raise ParameterError(f"snapshot time {ts:g} s is outside the run "
                                 f"[{t[0]:g}, {t[-1]:g}] s")
        mode, idx = "snapshot", np.array([int(np.argmin(np.abs(t - ts)))])
    else:
        mode, idx = "animation", select_frames(t, fps, max_frames)
    scenario = meta.get("scenario") or Path(result_dir).name
    status = meta.get("status", "ok")
    partial = " (partial run: %s)" % status if meta.get("partial") or status != "ok" else ""
    if dropped:
        partial += f" ({dropped} non-finite samples left out)"
    title = f"mmctl: {scenario}{partial}{thinned}"
    meta_file = Path(result_dir) / "meta.json"
    for k, spec in zip(arms_drawn, arm_specs):          # the arms the run names, loadable
        problem = path_problem(spec)
        if problem:
            raise ResultFolderError(f"{meta_file}: arms[{k + 1}] = {shown(spec)}: {problem}")
    names = list(meta.get("arm_names") or meta["arms"])
    labels = [f"{i + 1} {names[i]}" if i < len(names) else str(i + 1) for i in arms_drawn]
    graph = _drawn_graph(meta.get("graph"), arms_drawn, len(meta["arms"]))
    try:
        html = formation_scene_html(
            arm_specs, base_poses, q[idx], t[idx],
            None if qL is None else qL[idx], mode=mode, ghost=ghost,
            title=title, compress=compress, locked_joints=tuple(meta.get("locked_joints") or ()),
            labels=labels, graph=graph)
    except (ModelError, ParameterError) as exc:
        raise ResultFolderError(f"{meta_file}: arms {_short(meta['arms'])} / base_poses: "
                                f"{exc}") from None
    target = Path(out) if out is not None else default_output(result_dir, snapshot_time)
    return atomic_write_text(target, html)


def _short(v) -> str:
    text = repr(v)
    return text if len(text) <= 80 else text[:60] + f"... ({len(text)} characters)"
