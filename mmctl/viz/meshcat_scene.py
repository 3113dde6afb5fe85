"""A Meshcat scene of a formation: Pinocchio arm models at their base poses, animated
by joint trajectories, as one self-contained, offline HTML page.

The scene is built **in process**: a :class:`meshcat.Visualizer` is given a
:class:`~mmctl.viz.page.RecordingWindow` instead of a ZeroMQ connection, so no
``meshcat-server`` process, socket or port is ever opened. Every command the visualizer
sends (``set_object``, ``set_transform``, ``set_property``, ``set_animation``) is
recorded and packed into the HTML (:mod:`mmctl.viz.page`), together with meshcat's
viewer script (``main.min.js``, inlined). The file needs no server, no network and no
other file: it opens from ``file://``.

Scene layout (meshcat paths)::

    /meshcat/formation/arm<i>_<name>          base pose of follower i (static)
        .../<joint>/<joint>/...               one node per Pinocchio joint, nested as in
                                              the kinematic tree; transform = liMi(q)
        .../<joint>/<geometry>                a visual geometry at its placement
    /meshcat/formation/leader_ghost[_<i>]     the first arm's model posed at q_L,
                                              translucent (the leader's reference)

Animating ``liMi`` per joint (instead of every geometry's world pose) keeps the file
small: a revolute joint only needs a quaternion track, and constant tracks are
dropped. Tracks are stored as float32 typed arrays in meshcat's msgpack stream and the
whole stream is gzip-compressed (decoded by the browser's ``DecompressionStream``).

Geometry comes from the same Pinocchio visual models the dynamics use
(``ArmModel.visual_model``) and is converted by Pinocchio's ``MeshcatVisualizer``
(primitives, STL/OBJ/DAE meshes with their textures inlined). Arms that share a model
and the ghost reuse the first arm's geometry through a small ``mmctl_clone`` extension
command, so seven identical example-robot-data arms carry their meshes once.

A saved run folder is rendered to such a page by :mod:`mmctl.viz.meshcat_html`.
"""
from __future__ import annotations

import html as html_lib
import math
import os
import warnings
from typing import Any, Sequence

import numpy as np

from ..errors import ParameterError
from .page import _F32, import_meshcat, recording_visualizer
from .scene_extras import arm_reach, draw_labels_and_graph, frame_view, skeleton_pieces

__all__ = ["formation_scene_html", "pose_to_matrix", "ViewWarning"]


class ViewWarning(UserWarning):
    """Something the view draws differently from the URDF (links without visuals)."""

#: default colour (RGB 0..1) and opacity of the leader's ghost arm
GHOST_COLOR = (0.2, 0.85, 0.35)
GHOST_OPACITY = 0.35
ROOT = "/meshcat/formation"


def pose_to_matrix(pose) -> np.ndarray:
    """4x4 homogeneous matrix of a base pose: ``[x, y, z, roll, pitch, yaw]`` (rad),
    a 4x4 array, or a ``pinocchio.SE3``."""
    import pinocchio as pin

    if isinstance(pose, pin.SE3):
        return np.asarray(pose.homogeneous, dtype=float)
    arr = np.asarray(pose, dtype=float)
    if arr.shape == (4, 4):
        return arr.copy()
    if arr.shape == (6,):
        T = np.eye(4)
        T[:3, :3] = pin.rpy.rpyToMatrix(float(arr[3]), float(arr[4]), float(arr[5]))
        T[:3, 3] = arr[:3]
        return T
    if arr.shape == (3,):
        T = np.eye(4)
        T[:3, 3] = arr
        return T
    raise ParameterError(f"base pose must be [x, y, z, roll, pitch, yaw], a 4x4 matrix or "
                         f"a pinocchio.SE3, got shape {arr.shape}")


def _segment(name: str) -> str:
    s = "".join(c if (c.isalnum() or c in "-_.") else "_" for c in str(name))
    return s or "_"


def _load_arm(spec, locked_joints: Sequence[str] = ()):
    """An ArmModel for ``spec`` (an ArmModel is returned as it is)."""
    if hasattr(spec, "model") and hasattr(spec, "visual_model"):
        return spec
    try:
        from ..models import load_arm
    except ImportError:  # models/__init__ not re-exporting yet
        from ..models.robot import load_arm
    if locked_joints:
        return load_arm(spec, locked_joints=locked_joints)
    return load_arm(spec)


def _load_arms(specs: Sequence, locked_joints: Sequence[str] = ()) -> list:
    """Load every distinct spec once; equal specs share one ArmModel (and so one copy of
    their meshes in the HTML)."""
    cache: dict[Any, Any] = {}
    arms = []
    for s in specs:
        key = s if isinstance(s, (str, bytes, os.PathLike)) else id(s)
        if isinstance(key, os.PathLike):
            key = os.fspath(key)
        if key not in cache:
            cache[key] = _load_arm(s, locked_joints)
        arms.append(cache[key])
    return arms


def _joint_paths(model, root: str) -> list[str]:
    """meshcat path of every joint node (index 0 = universe = the arm root)."""
    paths = [root]
    for j in range(1, model.njoints):
        paths.append(paths[model.parents[j]] + "/" + _segment(model.names[j]))
    return paths


def _geometry_paths(visual_model, joint_paths: list[str]) -> dict[str, str]:
    return {g.name: joint_paths[g.parentJoint] + "/" + _segment(g.name)
            for g in visual_model.geometryObjects}


def _geometry_static_transform(g) -> np.ndarray:
    """The geometry's placement in its joint frame, with its mesh scale."""
    T = np.asarray(g.placement.homogeneous, dtype=float).copy()
    T[:3, :3] = T[:3, :3] @ np.diag(np.asarray(g.meshScale, dtype=float))
    return T


def _load_geometry(vis, arm, geom_paths: dict[str, str]) -> list[str]:
    """Send every visual geometry of ``arm`` (Pinocchio's converter); returns the names
    that could not be converted."""
    import pinocchio as pin
    from pinocchio.visualize import MeshcatVisualizer

    class _Loader(MeshcatVisualizer):
        def getViewerNodeName(self, geometry_object, geometry_type):  # noqa: N802
            return geom_paths[geometry_object.name]

    loader = _Loader(arm.model, arm.collision_model, arm.visual_model)
    loader.viewer = vis
    failed = []
    for g in arm.visual_model.geometryObjects:
        n = len(vis.window.entries)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            loader.loadViewerGeometryObject(g, pin.GeometryType.VISUAL)
        if len(vis.window.entries) == n:
            failed.append(g.name)
    return failed


def _joint_tracks(model, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """liMi of every joint over frames: positions (F, njoints, 3), quaternions
    (F, njoints, 4) in three.js order (x, y, z, w), sign-continuous."""
    import pinocchio as pin

    data = model.createData()
    F = q.shape[0]
    nj = model.njoints
    pos = np.zeros((F, nj, 3))
    quat = np.zeros((F, nj, 4))
    quat[..., 3] = 1.0
    for f in range(F):
        pin.forwardKinematics(model, data, q[f])
        for j in range(1, nj):
            M = data.liMi[j]
            pos[f, j] = M.translation
            quat[f, j] = pin.Quaternion(M.rotation).coeffs()  # x, y, z, w
    # keep each quaternion track on one hemisphere (smooth interpolation, constancy test)
    if F > 1:
        dots = np.sum(quat[1:] * quat[:-1], axis=-1)
        flips = np.cumprod(np.where(dots < 0, -1.0, 1.0), axis=0)
        quat[1:] *= flips[..., None]
    return pos, quat


def _world_points(model, visual_model, q: np.ndarray, T_base: np.ndarray) -> np.ndarray:
    """Formation-frame positions of every joint and visual-geometry origin at a few
    configurations (for framing the camera)."""
    import pinocchio as pin

    data = model.createData()
    geoms = [(g.parentJoint, np.asarray(g.placement.translation))
             for g in visual_model.geometryObjects]
    pts = [T_base[:3, 3]]
    for qi in q:
        pin.forwardKinematics(model, data, qi)
        local = [data.oMi[j].translation for j in range(1, model.njoints)]
        local += [data.oMi[j].act(p) for j, p in geoms]
        for p in local:
            pts.append(T_base[:3, :3] @ p + T_base[:3, 3])
    return np.asarray(pts)


def _transform_from(pos, quat) -> np.ndarray:
    import pinocchio as pin

    T = np.eye(4)
    x, y, z, w = (float(v) for v in quat)
    T[:3, :3] = pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()
    T[:3, 3] = pos
    return T


class _ArrayTrack:
    """A meshcat animation track stored as float32 typed arrays (``times``/``values``,
    which three.js' ``AnimationClip.parse`` reads directly) instead of meshcat's list of
    ``{"time", "value"}`` dicts: ~10x smaller for long runs."""

    __slots__ = ("name", "jstype", "times", "values")

    def __init__(self, name: str, jstype: str, times: np.ndarray, values: np.ndarray):
        self.name, self.jstype = name, jstype
        self.times = np.ascontiguousarray(times, dtype="<f4")
        self.values = np.ascontiguousarray(values, dtype="<f4").reshape(-1)

    def lower(self) -> dict:
        import umsgpack

        return {"name": "." + self.name, "type": self.jstype,
                "times": umsgpack.Ext(_F32, self.times.tobytes()),
                "values": umsgpack.Ext(_F32, self.values.tobytes())}


def _add_joint_animation(anim, vis, paths, pos, quat, times, tol=1e-7) -> int:
    """Static transform (frame 0) on every joint node, plus a track for every
    non-constant position/quaternion. Returns the number of tracks added."""
    from meshcat.animation import AnimationClip

    ntracks = 0
    for j in range(1, len(paths)):
        node = vis[paths[j]]
        node.set_transform(_transform_from(pos[0, j], quat[0, j]))
        if anim is None or len(times) < 2:
            continue
        tracks = {}
        if np.ptp(pos[:, j], axis=0).max() > tol:
            tracks["position"] = _ArrayTrack("position", "vector3", times, pos[:, j])
        if np.ptp(quat[:, j], axis=0).max() > tol:
            tracks["quaternion"] = _ArrayTrack("quaternion", "quaternion", times, quat[:, j])
        if tracks:
            anim.clips[node.path] = AnimationClip(tracks=tracks, fps=1.0)
            ntracks += len(tracks)
    return ntracks


def _upright(arm) -> np.ndarray:
    """Rotation (4x4) taking the arm's world gravity direction to -z."""
    import pinocchio as pin

    g = np.asarray(getattr(arm, "default_gravity", (0.0, 0.0, -9.81)), dtype=float)
    T = np.eye(4)
    if np.linalg.norm(g) > 0:
        T[:3, :3] = pin.Quaternion.FromTwoVectors(g / np.linalg.norm(g),
                                                  np.array([0.0, 0.0, -1.0])).toRotationMatrix()
    return T


def _as_array(x, name: str, ndim: int) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.ndim != ndim:
        raise ParameterError(f"{name} must have {ndim} dimensions, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name} contains non-finite values")
    return arr


# --------------------------------------------------------------------------------------
# public API


def formation_scene_html(arm_specs: Sequence, base_poses: Sequence, q_frames, times,
                         q_leader=None, mode: str = "animation", *,
                         snapshot_time: float | None = None, ghost: str = "first",
                         title: str | None = None, overlay: str | None = None,
                         compress: bool = True, loop: bool = False,
                         locked_joints: Sequence[str] = (), upright: bool = True,
                         camera_points=None, labels: Sequence[str] | None = None,
                         graph=None) -> str:
    """One self-contained HTML page showing a formation.

    Parameters
    ----------
    arm_specs : n arm specs for :func:`mmctl.models.load_arm` ('R-1', a URDF path, an
        example-robot-data name) or ArmModel objects. May be empty (an empty scene).
    base_poses : n base poses, ``[x, y, z, roll, pitch, yaw]`` / 4x4 / ``pin.SE3``.
    q_frames : (F, n, N) joint positions of the followers, one row per frame.
    times : (F,) increasing times (s) of the frames.
    q_leader : (F, N) leader reference q_L, drawn as a translucent ghost of the first
        arm's model (``ghost='first'``: at the first arm's base; ``'all'``: at every
        base; ``'none'``: not drawn).
    mode : ``'animation'`` (every frame is a keyframe of meshcat's animation, played
        once in real time, with play/pause/scrub in the Controls panel) or
        ``'snapshot'`` (a still scene at ``snapshot_time``, default the last frame;
        the nearest frame is shown).
    locked_joints : joint names locked when loading specs (as the run did).
    upright : rotate the whole formation so that the first arm's gravity direction
        (``ArmModel.default_gravity``: -y for the planar Table-2 arms) points down the
        viewer's -z; URDF arms (gravity -z) are shown as they are.
    camera_points : optional (k, 3) points, in the viewer's z-up frame (after the
        ``upright`` rotation), that the camera frames; default: the arms' joint and
        geometry origins over the run and the box of the bases grown by each arm's
        reach. Equal points give equal cameras (and grids).
    labels : optional n texts drawn above the bases (camera-facing); default the
        follower ids 1..n. ``()`` draws none.
    graph : optional ``{"adjacency": (n, n), "pinned": (n,)}`` (as meta.json's
        ``graph``): one line per edge between the bases (an arc with an arrow head at
        the receiver) and the leader as a gold sphere with lines to the pinned arms.

    Links without a ``<visual>`` are drawn as their kinematic skeleton (capsules
    between joint frames, :func:`mmctl.viz.scene_extras.skeleton_pieces`), with one
    :class:`ViewWarning` per arm model naming the arm and the count.
    """
    if mode not in ("animation", "snapshot"):
        raise ParameterError(f"mode must be 'animation' or 'snapshot', got {mode!r}")
    if ghost not in ("first", "all", "none"):
        raise ParameterError(f"ghost must be 'first', 'all' or 'none', got {ghost!r}")
    specs = list(arm_specs)
    poses = [pose_to_matrix(p) for p in base_poses]
    n = len(specs)
    if len(poses) != n:
        raise ParameterError(f"{n} arms but {len(poses)} base poses")
    t = _as_array(times, "times", 1)
    F = t.shape[0]
    if F < 1:
        raise ParameterError("times is empty: at least one frame is needed")
    if F > 1 and np.any(np.diff(t) <= 0):
        raise ParameterError("times must be strictly increasing")
    q = _as_array(q_frames, "q_frames", 3) if n else np.zeros((F, 0, 0))
    if q.shape[:2] != (F, n):
        raise ParameterError(f"q_frames must have shape (F={F}, n={n}, N), got {q.shape}")

    arms = _load_arms(specs, locked_joints)
    for i, arm in enumerate(arms):
        if arm.model.nq != q.shape[2]:
            raise ParameterError(f"arm {i} ({getattr(arm, 'name', specs[i])}) has nq="
                                 f"{arm.model.nq} but the trajectory has N={q.shape[2]} "
                                 f"joints (a run that locked joints must say which: "
                                 f"locked_joints / meta.json 'locked_joints')")
    qL = None
    if q_leader is not None and n and ghost != "none":
        qL = _as_array(q_leader, "q_leader", 2)
        if qL.shape != (F, arms[0].model.nq):
            raise ParameterError(f"q_leader must have shape (F={F}, N={arms[0].model.nq}), "
                                 f"got {qL.shape}")

    if mode == "snapshot":
        ts = float(t[-1]) if snapshot_time is None else float(snapshot_time)
        k = int(np.argmin(np.abs(t - ts)))
        t, q = t[k:k + 1], q[k:k + 1]
        qL = None if qL is None else qL[k:k + 1]
        F = 1
    animate = mode == "animation" and F > 1

    names = [_segment(getattr(a, "name", None) or specs[i]) for i, a in enumerate(arms)]
    if title is None:
        title = f"mmctl formation: {n} arm{'s' if n != 1 else ''}"
    if overlay is None:
        span = (f"t = {t[0]:g} to {t[-1]:g} s, {F} frames" if animate
                else f"t = {t[0]:g} s")
        overlay = html_lib.escape(f"{title} ({span})")
        if qL is not None:
            overlay += " &middot; translucent green: leader reference q<sub>L</sub>"

    import_meshcat()
    from meshcat.animation import Animation

    T_root = _upright(arms[0]) if (arms and upright) else np.eye(4)
    with recording_visualizer(title=title, overlay=overlay, compress=compress) as vis:
        anim = Animation(default_framerate=1) if animate else None
        rel = t - t[0]
        first_of_model: dict[Any, tuple[int, dict[str, str]]] = {}
        skeletons: dict[int, list] = {}
        cam_pts = []
        for i, arm in enumerate(arms):
            arm_root = f"{ROOT}/arm{i}_{names[i]}"
            vis[arm_root].set_transform(poses[i])
            jpaths = _joint_paths(arm.model, arm_root)
            gpaths = _geometry_paths(arm.visual_model, jpaths)
            key = id(arm)
            if key in first_of_model:
                _, src_paths = first_of_model[key]
                for g in arm.visual_model.geometryObjects:
                    if g.name in src_paths:
                        vis.window.send_extension({"type": "mmctl_clone",
                                                   "src": src_paths[g.name],
                                                   "dst": gpaths[g.name]})
            else:
                failed = _load_geometry(vis, arm, gpaths)
                if failed:
                    warnings.warn(f"arm {i}: geometries not shown: {failed}", stacklevel=2)
                first_of_model[key] = (i, {k: v for k, v in gpaths.items()
                                           if k not in failed})
            for g in arm.visual_model.geometryObjects:
                vis[gpaths[g.name]].set_transform(_geometry_static_transform(g))
            if key not in skeletons:
                skeletons[key] = skeleton_pieces(arm.model, arm.visual_model)
                moving = [pc for pc in skeletons[key] if pc[1] > 0]
                if moving:
                    nj = len({pc[1] for pc in moving})
                    warnings.warn(f"arm {getattr(arm, 'name', specs[i])}: {nj} of "
                                  f"{arm.model.njoints - 1} links have no <visual>; drawing "
                                  f"their kinematic skeleton", ViewWarning, stacklevel=2)
            for pname, j, obj, T in skeletons[key]:
                vis[f"{jpaths[j]}/{pname}"].set_object(obj)
                vis[f"{jpaths[j]}/{pname}"].set_transform(T)
            pos, quat = _joint_tracks(arm.model, q[:, i])
            _add_joint_animation(anim, vis, jpaths, pos, quat, rel)
            sample = q[np.unique(np.linspace(0, F - 1, min(F, 25)).astype(int)), i]
            cam_pts.append(_world_points(arm.model, arm.visual_model, sample, poses[i]))

        if qL is not None:
            arm0 = arms[0]
            _, src_paths = first_of_model[id(arm0)]
            pos, quat = _joint_tracks(arm0.model, qL)
            bases = [0] if ghost == "first" else list(range(n))
            for b in bases:
                groot = f"{ROOT}/leader_ghost" + ("" if ghost == "first" else f"_{b}")
                vis[groot].set_transform(poses[b])
                jpaths = _joint_paths(arm0.model, groot)
                gpaths = _geometry_paths(arm0.visual_model, jpaths)
                for g in arm0.visual_model.geometryObjects:
                    if g.name not in src_paths:
                        continue
                    vis.window.send_extension({
                        "type": "mmctl_clone", "src": src_paths[g.name], "dst": gpaths[g.name],
                        "ghost": {"color": list(GHOST_COLOR), "opacity": GHOST_OPACITY}})
                    vis[gpaths[g.name]].set_transform(_geometry_static_transform(g))
                src_j = _joint_paths(arm0.model, f"{ROOT}/arm0_{names[0]}")
                for pname, j, _, T in skeletons.get(id(arm0), []):
                    vis.window.send_extension({
                        "type": "mmctl_clone", "src": f"{src_j[j]}/{pname}",
                        "dst": f"{jpaths[j]}/{pname}",
                        "ghost": {"color": list(GHOST_COLOR), "opacity": GHOST_OPACITY}})
                    vis[f"{jpaths[j]}/{pname}"].set_transform(T)
                _add_joint_animation(anim, vis, jpaths, pos, quat, rel)

        up = -np.asarray(getattr(arms[0], "default_gravity", (0, 0, -9.81)), dtype=float) \
            if arms else np.array([0.0, 0.0, 1.0])
        reaches = [arm_reach(a.model) for a in arms]
        if labels is None:
            labels = [str(i + 1) for i in range(n)]
        cam_pts.append(draw_labels_and_graph(vis, ROOT, poses, up, reaches,
                                             list(labels) or None, graph))
        for T, r in zip(poses, reaches):      # the bases' box grown by each reach
            cam_pts.append(T[:3, 3] + r * np.vstack([np.eye(3), -np.eye(3)]))
        if camera_points is not None:
            pts = np.asarray(camera_points, dtype=float).reshape(-1, 3)
        else:
            pts = np.concatenate(cam_pts) if cam_pts else np.zeros((0, 3))
            pts = pts @ T_root[:3, :3].T + T_root[:3, 3]
        frame_view(vis, pts, T_root, ROOT)
        if anim is not None and anim.clips:
            vis.set_animation(anim, play=True, repetitions=(math.inf if loop else 1))
        return vis.static_html()
