"""What a formation view draws besides the URDF's own visuals (issue 21): the kinematic
skeleton of links without a ``<visual>``, text labels with the arms' ids, and the
communication graph between the bases with the leader marked.

* **Skeleton** (:func:`skeleton_pieces`): for every moving joint whose link has no
  visual geometry, a cylinder from the joint's origin to each child joint and to each
  frame on the link (a tool frame), a sphere at the joint and at each end (capsules);
  the radius is sized from the arm's total link length. A base without a visual gets
  a sphere. Pieces hang under the joint nodes, so they follow the animation.
* **Labels** (:func:`label_object`): camera-facing sprites (three.js ``Sprite``) whose
  texture is a small PNG of the text drawn with matplotlib's Agg canvas (meshcat 0.3's
  viewer has no text object); depth test off, so a label is never hidden by an arm.
* **Graph** (:func:`graph_edges`, :func:`edge_polyline`): one line object per edge of
  the adjacency (follower j -> follower i when a_ij != 0) and per pinned follower
  (leader -> follower i when b_i != 0), drawn as an arc with an arrow head at the
  receiver (bases in a row would otherwise put every edge on one line), plus a gold
  sphere for the leader above the formation's centre.
* **Camera** (:func:`frame_view`): the formation's box centred on the viewer's origin,
  the orbit controls' target set there, the camera far enough to see the whole box.
"""
from __future__ import annotations

import io
from typing import Sequence

import numpy as np

__all__ = ["skeleton_pieces", "links_without_visuals", "label_object", "graph_edges",
           "edge_polyline", "arm_reach", "frame_view", "draw_labels_and_graph", "SKELETON_COLORS", "LEADER_COLOR", "EDGE_COLORS"]

SKELETON_COLORS = (0x2f6fbf, 0xd9822b, 0x3a9d5d, 0x9b59b6, 0xc0392b, 0x16a085)
LEADER_COLOR = 0xf5c518
#: leader -> follower, follower -> follower
EDGE_COLORS = (0xc0392b, 0x2c5d9e)


def _joint_targets(model, j: int) -> list[np.ndarray]:
    """Points (in joint j's frame) the link of joint j reaches: child joints, frames."""
    pts = [np.asarray(model.jointPlacements[c].translation, dtype=float)
           for c in range(1, model.njoints) if model.parents[c] == j]
    for f in model.frames:
        if f.parentJoint == j and (j > 0 or f.name != "universe"):
            pts.append(np.asarray(f.placement.translation, dtype=float))
    out: list[np.ndarray] = []
    for p in pts:
        if np.linalg.norm(p) > 1e-9 and not any(np.allclose(p, o, atol=1e-9) for o in out):
            out.append(p)
    if not out and j > 0:            # a last link with no tool frame: to its centre of mass
        c = np.asarray(model.inertias[j].lever, dtype=float)
        if np.linalg.norm(c) > 1e-9:
            out.append(c)
    return out


def links_without_visuals(model, visual_model) -> list[int]:
    """Moving joints (indices >= 1) none of whose geometry is a visual."""
    drawn = {int(g.parentJoint) for g in visual_model.geometryObjects}
    return [j for j in range(1, model.njoints) if j not in drawn]


def arm_reach(model) -> float:
    """Sum of the lengths of every joint-to-child segment at the neutral pose (m)."""
    total = 0.0
    for j in range(model.njoints):
        total += sum(float(np.linalg.norm(p)) for p in _joint_targets(model, j))
    return total


def _cylinder_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pose of a meshcat cylinder (axis y, centred) from a to b."""
    d = b - a
    L = float(np.linalg.norm(d))
    y = d / L
    ref = np.array([1.0, 0.0, 0.0]) if abs(y[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    x = np.cross(y, ref)
    x /= np.linalg.norm(x)
    z = np.cross(x, y)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, 0.5 * (a + b)
    return T


def skeleton_pieces(model, visual_model) -> list[tuple[str, int, object, np.ndarray]]:
    """(name, joint index, meshcat object, static pose in the joint frame) of every
    skeleton piece for the links without visuals (and a base sphere when joint 0 has
    none). Empty when every link has a visual."""
    import meshcat.geometry as g

    missing = links_without_visuals(model, visual_model)
    if not missing:
        return []
    drawn = {int(gm.parentJoint) for gm in visual_model.geometryObjects}
    reach = max(arm_reach(model), 0.05)
    r = float(np.clip(0.03 * reach, 0.004, 0.06))
    pieces = []
    joints = ([0] if 0 not in drawn else []) + missing
    for j in joints:
        color = 0x555555 if j == 0 else SKELETON_COLORS[(j - 1) % len(SKELETON_COLORS)]
        mat = g.MeshLambertMaterial(color=color)
        ends = _joint_targets(model, j) if j > 0 else []
        rj = 1.6 * r if j == 0 else 1.35 * r
        pieces.append((f"mmctl_skeleton_joint{j}", j, g.Mesh(g.Sphere(rj), mat), np.eye(4)))
        for k, p in enumerate(ends):
            L = float(np.linalg.norm(p))
            pieces.append((f"mmctl_skeleton_link{j}_{k}", j,
                           g.Mesh(g.Cylinder(L, r), mat), _cylinder_between(np.zeros(3), p)))
            T = np.eye(4)
            T[:3, 3] = p
            pieces.append((f"mmctl_skeleton_end{j}_{k}", j, g.Mesh(g.Sphere(r), mat), T))
    return pieces


# ------------------------------------------------------------------------- labels
def _text_png(text: str, color: str = "#111111", background: str = "#ffffffd0"
              ) -> tuple[bytes, float]:
    """A PNG of ``text`` and its width / height ratio."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    h_in = 0.42
    w_in = max(0.42, 0.13 * len(text) + 0.22)
    fig = Figure(figsize=(w_in, h_in), dpi=100)
    FigureCanvasAgg(fig)
    fig.patch.set_alpha(0.0)
    fig.text(0.5, 0.5, text, ha="center", va="center", fontsize=17, color=color,
             fontweight="bold",
             bbox=dict(boxstyle="round,pad=0.15", fc=background, ec="none"))
    buf = io.BytesIO()
    fig.savefig(buf, format="png", transparent=True)
    return buf.getvalue(), w_in / h_in


def label_object(text: str, height: float, color: str = "#111111"):
    """(meshcat object, scale 4x4) of a camera-facing text label ``height`` m tall."""
    import meshcat.geometry as g

    class _SpriteMaterial(g.GenericMaterial):
        _type = "SpriteMaterial"

    class _Sprite(g.Object):
        _type = "Sprite"

    png, aspect = _text_png(text, color=color)
    mat = _SpriteMaterial(map=g.ImageTexture(image=g.PngImage(png)), transparent=True,
                          depthTest=False, depthWrite=False)
    S = np.diag([height * aspect, height, height, 1.0])
    return _Sprite(g.Box([1.0, 1.0, 1.0]), mat), S


# -------------------------------------------------------------------------- graph
def graph_edges(graph, n: int) -> list[tuple[int, int]]:
    """Directed edges (sender, receiver) of ``{"adjacency", "pinned"}`` for n followers
    (0-based), the leader as -1: (j, i) when a_ij != 0, (-1, i) when b_i != 0."""
    A = np.asarray(graph["adjacency"], dtype=float)
    b = np.asarray(graph["pinned"], dtype=float)
    if A.shape != (n, n) or b.shape != (n,):
        from ..errors import ParameterError
        raise ParameterError(f"graph: adjacency {A.shape} / pinned {b.shape} do not match "
                             f"{n} arms")
    edges = [(-1, i) for i in range(n) if b[i] != 0]
    edges += [(j, i) for i in range(n) for j in range(n) if i != j and A[i, j] != 0]
    return edges


def edge_polyline(a: np.ndarray, b: np.ndarray, bulge: np.ndarray, head: float,
                  samples: int = 24) -> np.ndarray:
    """(k, 3) points of an arc from a to b (quadratic Bezier, control point at the
    midpoint + ``bulge``) followed by an arrow head of size ``head`` at b."""
    s = np.linspace(0.0, 1.0, samples)[:, None]
    c = 0.5 * (a + b) + bulge
    arc = (1 - s) ** 2 * a + 2 * (1 - s) * s * c + s ** 2 * b
    d = arc[-1] - arc[-2]
    d /= max(np.linalg.norm(d), 1e-12)
    side = bulge / max(np.linalg.norm(bulge), 1e-12) if np.linalg.norm(bulge) > 1e-12 \
        else np.array([0.0, 0.0, 1.0])
    side = side - d * (side @ d)
    side /= max(np.linalg.norm(side), 1e-12)
    w1 = b - head * d + 0.5 * head * side
    w2 = b - head * d - 0.5 * head * side
    return np.vstack([arc, w1, b, w2])


def formation_frame(poses: Sequence[np.ndarray], up: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre of the bases, the unit 'up' and a unit horizontal direction across the
    row of bases (perpendicular to its main axis), all in the formation frame."""
    P = np.array([T[:3, 3] for T in poses])
    centre = P.mean(axis=0)
    up = up / max(np.linalg.norm(up), 1e-12)
    X = P - centre
    X -= np.outer(X @ up, up)
    main = np.array([1.0, 0.0, 0.0])
    if len(P) > 1 and np.abs(X).max() > 1e-9:
        main = np.linalg.svd(X, full_matrices=False)[2][0]
    across = np.cross(up, main)
    if np.linalg.norm(across) < 1e-9:
        across = np.cross(up, np.array([0.0, 1.0, 0.0]))
    return centre, up, across / np.linalg.norm(across)


def draw_labels_and_graph(vis, root: str, poses: Sequence[np.ndarray], up: np.ndarray,
                          reaches: Sequence[float], labels: Sequence[str] | None,
                          graph=None) -> np.ndarray:
    """Labels above every base and the graph's edges (``graph``: adjacency/pinned over
    the drawn arms), under ``root`` (formation frame). Returns the formation-frame
    points they occupy (for the camera)."""
    import meshcat.geometry as g

    n = len(poses)
    if n == 0:
        return np.zeros((0, 3))
    P = np.array([T[:3, 3] for T in poses])
    centre, up, across = formation_frame(poses, up)
    reach = float(max(max(reaches), 0.1))
    span = float(np.ptp(P, axis=0).max()) if n > 1 else 0.0
    h = max(0.25 * reach, 0.03 * span)
    pts = [P]
    if labels is not None:
        for i, text in enumerate(labels):
            obj, S = label_object(str(text), h)
            T = S.copy()
            T[:3, 3] = P[i] + up * (reaches[i] + 0.9 * h)
            vis[f"{root}/labels/arm{i}"].set_object(obj)
            vis[f"{root}/labels/arm{i}"].set_transform(T)
            pts.append(T[:3, 3][None])
    if graph is not None:
        edges = graph_edges(graph, n)
        lift = 0.02 * reach
        leader = centre + up * (max(reaches) + 3.0 * h) - across * (0.15 * span + reach)
        base = P + up * lift
        if any(s < 0 for s, _ in edges):
            vis[f"{root}/graph/leader"].set_object(
                g.Mesh(g.Sphere(0.45 * h), g.MeshLambertMaterial(color=LEADER_COLOR)))
            T = np.eye(4)
            T[:3, 3] = leader
            vis[f"{root}/graph/leader"].set_transform(T)
            obj, S = label_object("leader L", h, color="#7a5b00")
            S[:3, 3] = leader + up * 1.2 * h
            vis[f"{root}/graph/leader_label"].set_object(obj)
            vis[f"{root}/graph/leader_label"].set_transform(S)
            pts.append(np.vstack([leader, S[:3, 3]]))
        pairs = {(s, r) for s, r in edges}
        for s, r in edges:
            a = leader if s < 0 else base[s]
            b = base[r]
            L = float(np.linalg.norm(b - a))
            sign = -1.0 if (s >= 0 and s > r and (r, s) in pairs) else 1.0
            bulge = np.zeros(3) if s < 0 else sign * across * (0.18 * L)
            line = edge_polyline(a, b, bulge, head=min(0.6 * h, 0.25 * L))
            color = EDGE_COLORS[0] if s < 0 else EDGE_COLORS[1]
            name = f"leader_to_{r}" if s < 0 else f"edge_{s}_to_{r}"
            vis[f"{root}/graph/{name}"].set_object(
                g.Line(g.PointsGeometry(line.T.astype(np.float32)),
                       g.LineBasicMaterial(color=color, linewidth=2)))
            pts.append(line)
    return np.vstack(pts)


def frame_view(vis, points: np.ndarray, T_root: np.ndarray, root: str) -> None:
    """Centre the formation on the viewer's origin (where meshcat's orbit controls
    look), scale the grid to the formation and place the camera to see all of it.

    ``points`` are in the display frame (after ``T_root``)."""
    import math

    import meshcat.transformations as tf

    if points.size == 0:
        center, half, axis = np.zeros(3), np.array([1.0, 1.0, 0.5]), np.array([1.0, 0.0])
        floor_z = 0.0
    else:
        lo, hi = points.min(axis=0), points.max(axis=0)
        floor_z = min(0.0, float(lo[2]))
        center, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        xy = points[:, :2] - center[:2]
        axis = np.array([1.0, 0.0])
        if len(xy) > 2 and np.ptp(xy, axis=0).max() > 1e-9:
            w, v = np.linalg.eigh(xy.T @ xy)
            axis = v[:, -1]
    radius = max(float(np.linalg.norm(half)) * 1.1 + 0.2, 0.8)
    shift = tf.translation_matrix(-center)
    vis[root].set_transform(shift @ T_root)
    # meshcat's grid is 20 m x 20 m (0.5 m cells): scale it to the formation and put it
    # under the formation: at z = 0, or lower if a link swings below the bases (planar
    # Table-2 arms hang down)
    grid_scale = max(1.0, math.ceil(2.2 * radius / 20.0))
    floor = tf.translation_matrix([0.0, 0.0, floor_z - center[2]])
    vis["/Grid"].set_transform(floor @ np.diag([grid_scale, grid_scale, 1.0, 1.0]))
    vis["/Axes"].set_transform(shift @ np.diag([grid_scale, grid_scale, grid_scale, 1.0]))
    # look across the formation's long horizontal axis u, from the front (-y side) and
    # a little from above, far enough to see the whole box (vertical fov 75 deg, a
    # landscape window)
    u = np.array([axis[0], axis[1], 0.0])
    w = np.array([-axis[1], axis[0], 0.0])
    if w[1] > 0:
        w = -w
    if u[0] < 0:
        u = -u
    if points.size:
        rel = points - center
        hu, hw = np.abs(rel @ u).max(), np.abs(rel @ w).max()
        hz = np.abs(rel[:, 2]).max()
    else:
        hu, hw, hz = 1.0, 1.0, 0.5
    dist = 1.3 * max(hu / 1.0, hz / 0.7, 0.8) + hw + 0.3
    direction = 0.3 * u + w + np.array([0.0, 0.0, 0.45])
    offset = direction / np.linalg.norm(direction) * dist
    cam = vis["/Cameras/default/rotated/<object>"]
    # the camera's parent frame is meshcat's y-up "rotated" frame: (x, y, z) -> (x, z, -y)
    cam.set_property("position", [float(offset[0]), float(offset[2]), float(-offset[1])])
    cam.set_property("far", float(max(100.0, 10.0 * radius)))
    # the orbit controls look at the formation's centre, which the shift put at the
    # origin (sent explicitly, in the camera's y-up parent frame)
    vis.window.send_extension({"type": "mmctl_camera_target", "target": [0.0, 0.0, 0.0],
                               "center_viewer": [float(c) for c in center]})
