"""Meshcat HTML views (mmctl.viz.meshcat_scene, mmctl.viz.meshcat_html, ``mmctl view``).

Unit tests check the HTML itself (self-contained, the animation's frames, atomic
writes, no meshcat server). The ``browser`` tests load the files in headless Chromium
from file:// with the network cut off and compare screenshots with an empty scene.
"""
from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from mmctl.errors import MmctlError, ParameterError
from mmctl.viz import meshcat_html as mh
from mmctl.viz import meshcat_scene as ms

CHROMIUM = "/usr/bin/chromium"
#: URLs that appear in the page as XML namespace names (never fetched)
NAMESPACE_URLS = ("http://www.w3.org/", "http://www.collada.org/2005/11/COLLADASchema")


# ------------------------------------------------------------------------ helpers
def make_run(folder: Path, arms=("R-1", "R-2", "R-3"), *, T=4.0, dt=0.05, N=2,
             base_poses=None, spacing=8.0, q_L=True) -> Path:
    """A small synthetic result folder (meta.json + trajectory.npz)."""
    folder.mkdir(parents=True, exist_ok=True)
    n = len(arms)
    t = np.round(np.arange(0.0, T + 1e-9, dt), 12)
    qL = np.stack([0.8 * np.sin(0.7 * t + k) for k in range(N)], axis=1)
    q = qL[:, None, :] + 0.4 * np.exp(-t)[:, None, None] * np.cos(np.arange(n))[None, :, None]
    if base_poses is None:
        base_poses = [[k * spacing, 0.0, 0.0, 0.0, 0.0, 0.0] for k in range(n)]
    meta = {"scenario": "viz-test", "status": "ok", "partial": False, "arms": list(arms),
            "arm_names": list(arms), "base_poses": base_poses, "dof": N, "dt": dt,
            "log_dt": dt, "duration": T}
    (folder / "meta.json").write_text(json.dumps(meta))
    arrays = {"t": t, "q": q, "dq": np.zeros_like(q)}
    if q_L:
        arrays["q_L"] = qL
    np.savez(folder / "trajectory.npz", **arrays)
    return folder


def remote_urls(text: str) -> list[str]:
    """http(s)/ws(s) URLs in ``text`` other than XML namespace names and the viewer's
    websocket template (``ws://${location.host}``, used only by ``viewer.connect()``,
    which these pages never call)."""
    urls = re.findall(r"(?:https?|wss?)://[^\s\"'<>()\\]+", text)
    return [u for u in urls if not u.startswith(NAMESPACE_URLS)
            and not u.startswith("ws://${location.host}")]


def commands(html: str, kind: str | None = None) -> list[dict]:
    cmds = mh.read_scene_commands(html)
    return [c for c in cmds if kind is None or c["type"] == kind]


def animation(html: str) -> dict:
    (anim,) = commands(html, "set_animation")
    return anim


def meshcat_server_pids() -> set[int]:
    """PIDs of every meshcat server process on the machine."""
    pids = set()
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if "meshcat.servers.zmqserver" in cmd or "meshcat-server" in cmd:
            pids.add(int(d.name))
    return pids


def child_pids() -> set[int]:
    me, kids = os.getpid(), set()
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == me:
                kids.add(int(d.name))
    return kids


# ------------------------------------------------------------------ self-contained
@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    d = make_run(tmp_path_factory.mktemp("run") / "small")
    out = mh.render_run_html(d, fps=20)
    return d, out, out.read_text(encoding="utf-8")


def test_html_is_one_self_contained_file(small_run):
    d, out, html = small_run
    assert out == d / "formation.html"
    low = html.lower()
    assert "<script src" not in low and not re.search(r"<script[^>]*\ssrc\s*=", low)
    assert "<link" not in low and "<iframe" not in low and "@import" not in low
    assert mh.html_remote_urls(html) == []
    assert remote_urls(html) == [], remote_urls(html)[:5]
    # meshcat's viewer is inlined, and so is the scene (no data: fetches needed either)
    assert "MeshCat" in html and "new MeshCat.Viewer" in html
    assert "viewer.connect" not in html and "fetch(" not in html.split("</script>")[-2]
    assert 'id="mmctl-scene" data-encoding="gzip"' in html
    payload = json.dumps(mh.read_scene_commands(html), default=str)
    assert remote_urls(payload) == []


def test_animation_has_one_frame_per_fps_step(small_run):
    _, _, html = small_run
    anim = animation(html)
    assert anim["options"] == {"play": True, "repetitions": 1}
    clips = anim["animations"]
    # 3 arms + ghost, 2 revolute joints each: one quaternion track per joint (the
    # constant joint offsets are static transforms, not tracks)
    assert len(clips) == 8
    assert all(c["path"].startswith("/meshcat/formation/") for c in clips)
    for c in clips:
        assert c["clip"]["fps"] == 1.0  # times in run seconds
        (track,) = c["clip"]["tracks"]
        assert track["name"] == ".quaternion" and track["type"] == "quaternion"
        assert track["times"].shape == (81,)  # 4 s at 20 fps, first and last frame
        assert track["values"].shape == (81 * 4,)
        assert track["times"][0] == 0 and track["times"][-1] == pytest.approx(4.0)
        quats = track["values"].reshape(-1, 4)
        assert np.allclose(np.linalg.norm(quats, axis=1), 1, atol=1e-5)
    ghost = [c for c in clips if "/leader_ghost/" in c["path"]]
    assert len(ghost) == 2


@pytest.mark.parametrize("dt, fps, frames", [(0.05, 5, 21), (0.01, 20, 81), (0.5, 20, 9),
                                              (0.05, 0.5, 3)])
def test_frames_are_subsampled_from_fps_and_duration(tmp_path, dt, fps, frames):
    d = make_run(tmp_path / "r", arms=("R-1",), dt=dt)
    html = mh.render_run_html(d, fps=fps).read_text()
    for c in animation(html)["animations"]:
        assert c["clip"]["tracks"][0]["times"].shape == (frames,)


def test_select_frames():
    t = np.arange(0, 350.0 + 1e-9, 0.01)
    idx = mh.select_frames(t, 20)
    assert len(idx) == 7001 and idx[0] == 0 and idx[-1] == len(t) - 1
    assert np.allclose(np.diff(t[idx]), 0.05)
    assert len(mh.select_frames(t[::100], 20)) == 351  # never more than the log
    assert len(mh.select_frames(t, 20, max_frames=500)) == 500
    assert list(mh.select_frames(np.array([0.0, 0.3, 1.0]), 1)) == [0, 2]
    assert list(mh.select_frames(np.array([2.0]), 20)) == [0]


def test_scene_names_arms_and_places_them(small_run):
    _, _, html = small_run
    tf = {c["path"]: np.array(c["matrix"]).reshape(4, 4).T for c in commands(html, "set_transform")}
    for i, name in enumerate(("R-1", "R-2", "R-3")):
        T = tf[f"/meshcat/formation/arm{i}_{name}"]
        assert np.allclose(T[:3, 3], [8.0 * i, 0, 0]) and np.allclose(T[:3, :3], np.eye(3))
    assert "/meshcat/formation/leader_ghost" in tf
    # every visual of every arm is in the scene, the ghost's as styled clones
    from mmctl.models import load_arm
    objects = {c["path"] for c in commands(html, "set_object")}
    for i, name in enumerate(("R-1", "R-2", "R-3")):
        arm = load_arm(name)
        assert sum(p.startswith(f"/meshcat/formation/arm{i}_") for p in objects) == \
            len(arm.visual_model.geometryObjects)
    clones = commands(html, "mmctl_clone")
    assert clones and all(c["dst"].startswith("/meshcat/formation/leader_ghost/")
                          and c["src"].startswith("/meshcat/formation/arm0_R-1/")
                          and c["ghost"]["opacity"] < 1 for c in clones)


def test_snapshot_shows_the_configuration_at_that_time(tmp_path):
    import pinocchio as pin
    from mmctl.models import load_arm

    d = make_run(tmp_path / "r", arms=("R-1", "R-2"))
    out = mh.render_run_html(d, snapshot_time=1.03)
    assert out == d / "formation_t1.03s.html"
    html = out.read_text()
    assert commands(html, "set_animation") == []
    with np.load(d / "trajectory.npz") as z:
        t, q = z["t"], z["q"]
    k = int(np.argmin(np.abs(t - 1.03)))
    tf = {c["path"]: np.array(c["matrix"]).reshape(4, 4).T for c in commands(html, "set_transform")}
    for i, name in enumerate(("R-1", "R-2")):
        arm = load_arm(name)
        data = arm.model.createData()
        pin.forwardKinematics(arm.model, data, q[k, i])
        T = tf[f"/meshcat/formation/arm{i}_{name}/joint1/joint2"]
        assert np.allclose(T, data.liMi[2].homogeneous, atol=1e-9)
    assert "t = 1.05 s" in html or "t = 1 s" in html


def test_ghost_options(tmp_path):
    d = make_run(tmp_path / "r", arms=("R-1", "R-2"), T=1.0)
    none = mh.render_run_html(d, tmp_path / "none.html", ghost="none").read_text()
    assert "leader_ghost" not in json.dumps(commands(none), default=str)
    every = mh.render_run_html(d, tmp_path / "all.html", ghost="all").read_text()
    paths = {c["path"] for c in commands(every, "set_transform")}
    assert {"/meshcat/formation/leader_ghost_0", "/meshcat/formation/leader_ghost_1"} <= paths
    d2 = make_run(tmp_path / "no_qL", arms=("R-1",), T=1.0, q_L=False)
    html = mh.render_run_html(d2).read_text()
    assert "leader_ghost" not in json.dumps(commands(html), default=str)


def test_formation_scene_html_api_and_empty_scene():
    html = ms.formation_scene_html(["R-1", "R-1"], [[0, 0, 0, 0, 0, 0], [3, 0, 0, 0, 0, 1.0]],
                                   np.zeros((3, 2, 2)), [0.0, 0.5, 1.0], np.zeros((3, 2)))
    # the second R-1 reuses the first one's geometry
    clones = [c for c in commands(html, "mmctl_clone") if "ghost" not in c]
    arm_objects = [c for c in commands(html, "set_object")
                   if c["path"].startswith("/meshcat/formation/arm")]
    assert len(clones) == len(arm_objects) > 0
    # plus the two labels, the arms' follower ids
    assert {c["path"] for c in commands(html, "set_object")} - {c["path"] for c in arm_objects} \
        == {"/meshcat/formation/labels/arm0", "/meshcat/formation/labels/arm1"}
    empty = ms.formation_scene_html([], [], np.zeros((1, 0, 0)), [0.0])
    assert commands(empty, "set_object") == [] and remote_urls(empty) == []
    with pytest.raises(ParameterError, match="mode"):
        ms.formation_scene_html([], [], np.zeros((1, 0, 0)), [0.0], mode="movie")
    with pytest.raises(ParameterError, match="q_frames"):
        ms.formation_scene_html(["R-1"], [[0] * 6], np.zeros((3, 2, 2)), [0.0, 1, 2])
    with pytest.raises(ParameterError, match="nq=2"):
        ms.formation_scene_html(["R-1"], [[0] * 6], np.zeros((3, 1, 3)), [0.0, 1, 2])


def test_recording_window_static_html_needs_no_server(monkeypatch):
    import meshcat
    import meshcat.geometry as g
    import meshcat.servers.zmqserver as zs
    import meshcat.visualizer as mv

    def no_server(*a, **k):
        raise AssertionError("a meshcat server was started")

    monkeypatch.setattr(mv, "start_zmq_server_as_subprocess", no_server)
    monkeypatch.setattr(zs, "start_zmq_server_as_subprocess", no_server)
    with mh.recording_visualizer() as vis:
        assert isinstance(vis, meshcat.Visualizer)
        vis["/box"].set_object(g.Box([1, 1, 1]))
        html = vis.static_html()
    assert vis.window.closed
    assert [c["path"] for c in commands(html, "set_object")] == ["/box"]
    assert remote_urls(html) == [] and mh.html_remote_urls(html) == []
    with pytest.raises(RuntimeError):
        with mh.recording_visualizer() as vis2:
            raise RuntimeError("boom")
    assert vis2.window.closed


def test_no_meshcat_server_process_is_left(tmp_path, monkeypatch):
    import meshcat.visualizer as mv

    started = []
    real_popen = subprocess.Popen

    def spy_popen(args, *a, **k):
        started.append(args)
        return real_popen(args, *a, **k)

    monkeypatch.setattr(subprocess, "Popen", spy_popen)
    monkeypatch.setattr(mv, "start_zmq_server_as_subprocess",
                        lambda *a, **k: pytest.fail("a meshcat server was started"))
    before_servers, before_kids = meshcat_server_pids(), child_pids()
    d = make_run(tmp_path / "r", arms=("R-1",), T=1.0)
    mh.render_run_html(d)
    mh.render_run_html(d, snapshot_time=0.5)
    assert not [a for a in started if "meshcat" in str(a)]
    assert meshcat_server_pids() <= before_servers
    assert child_pids() <= before_kids


# --------------------------------------------------------------------- atomic write
def test_write_is_atomic(tmp_path, monkeypatch):
    d = make_run(tmp_path / "r", arms=("R-1",), T=1.0)
    target = d / "formation.html"
    target.write_text("OLD")
    calls = []
    real_replace = os.replace

    def failing_replace(src, dst):
        calls.append((Path(src), Path(dst)))
        assert Path(src).parent == Path(dst).parent and Path(src).stat().st_size > 0
        raise OSError("disk full (simulated)")

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(OSError, match="simulated"):
        mh.render_run_html(d)
    assert target.read_text() == "OLD"
    assert calls and calls[0][1] == target
    assert sorted(p.name for p in d.iterdir()) == ["formation.html", "meta.json",
                                                   "trajectory.npz"]
    monkeypatch.setattr(os, "replace", real_replace)
    assert mh.render_run_html(d) == target and target.read_text().startswith("<!DOCTYPE html>")
    assert sorted(p.name for p in d.iterdir()) == ["formation.html", "meta.json",
                                                   "trajectory.npz"]


# ---------------------------------------------------------------- errors and the CLI
def run_cli(argv, monkeypatch):
    import mmctl.cli as cli

    monkeypatch.setattr(cli, "COMMANDS", ("view",))  # only this command's module
    return cli.main(argv)


def test_cli_writes_animation_and_snapshot(tmp_path, monkeypatch, capsys):
    d = make_run(tmp_path / "r", arms=("R-1", "R-2"), T=1.0)
    out = tmp_path / "view" / "f.html"
    assert run_cli(["view", str(d), "--out", str(out), "--fps", "10"], monkeypatch) == 0
    assert str(out) in capsys.readouterr().out
    assert animation(out.read_text())["animations"][0]["clip"]["tracks"][0]["times"].shape == (11,)
    assert run_cli(["view", str(d), "--snapshot", "0.5", "--quiet"], monkeypatch) == 0
    assert capsys.readouterr().out == ""
    assert (d / "formation_t0.5s.html").is_file()


@pytest.mark.parametrize("args, message", [
    (["--fps", "0"], "--fps must be in (0, 240], got 0"),
    (["--fps", "-3"], "--fps must be in"),
    (["--fps", "nan"], "--fps must be in"),
    (["--fps", "1000"], "--fps must be in"),
    (["--snapshot", "7.5"], "snapshot time 7.5 s is outside the run [0, 1] s"),
    (["--snapshot", "-1"], "outside the run"),
])
def test_cli_rejects_bad_options(tmp_path, monkeypatch, capsys, args, message):
    d = make_run(tmp_path / "r", arms=("R-1",), T=1.0)
    assert run_cli(["view", str(d), *args], monkeypatch) == 2
    err = capsys.readouterr().err
    assert err.startswith("mmctl view: error: ") and message in err and "Traceback" not in err
    assert not (d / "formation.html").exists()


def test_cli_rejects_missing_or_broken_results(tmp_path, monkeypatch, capsys):
    assert run_cli(["view", str(tmp_path / "nope")], monkeypatch) == 2
    assert "does not exist" in capsys.readouterr().err
    d = make_run(tmp_path / "r", arms=("R-1",), T=1.0)
    (d / "trajectory.npz").unlink()
    assert run_cli(["view", str(d)], monkeypatch) == 2
    assert "trajectory.npz is missing" in capsys.readouterr().err
    (d / "trajectory.npz").write_bytes(b"not a zip")
    assert run_cli(["view", str(d)], monkeypatch) == 2
    assert "cannot be read" in capsys.readouterr().err
    d2 = make_run(tmp_path / "r2", arms=("R-1",), T=1.0)
    (d2 / "meta.json").write_text("{")
    assert run_cli(["view", str(d2)], monkeypatch) == 2
    assert "not valid JSON" in capsys.readouterr().err
    (d2 / "meta.json").write_text(json.dumps({"arms": ["R-1", "R-2"], "base_poses": [[0] * 6] * 2}))
    assert run_cli(["view", str(d2)], monkeypatch) == 2
    assert "q must have shape" in capsys.readouterr().err
    (d2 / "meta.json").write_text(json.dumps({"arms": ["no-such-robot"], "base_poses": [[0] * 6]}))
    assert run_cli(["view", str(d2)], monkeypatch) == 2
    assert "no-such-robot" in capsys.readouterr().err
    f = tmp_path / "file"
    f.write_text("x")
    assert run_cli(["view", str(f)], monkeypatch) == 2
    assert "is not a folder" in capsys.readouterr().err


def test_partial_run_with_non_finite_tail(tmp_path):
    d = make_run(tmp_path / "r", arms=("R-1",), T=1.0)
    with np.load(d / "trajectory.npz") as z:
        arrays = dict(z)
    arrays["q"][-3:] = np.nan
    np.savez(d / "trajectory.npz", **arrays)
    meta = json.loads((d / "meta.json").read_text())
    meta.update(status="q went non-finite", partial=True)
    (d / "meta.json").write_text(json.dumps(meta))
    html = mh.render_run_html(d, fps=20).read_text()
    assert "partial run: q went non-finite" in html and "3 non-finite samples" in html
    times = animation(html)["animations"][0]["clip"]["tracks"][0]["times"]
    assert times[-1] == pytest.approx(0.85)


def test_api_errors_are_mmctl_errors(tmp_path):
    d = make_run(tmp_path / "r", arms=("R-1",), T=1.0)
    for bad in (0, -1, math.inf, "x"):
        with pytest.raises(ParameterError):
            mh.render_run_html(d, fps=bad)
    with pytest.raises(ParameterError, match="outside the run"):
        mh.render_run_html(d, snapshot_time=2.0)
    with pytest.raises(mh.ResultFolderError):
        mh.render_run_html(tmp_path / "missing")
    assert issubclass(mh.ResultFolderError, MmctlError)


# ----------------------------------------------------------- example-robot-data arms
@pytest.fixture(scope="module")
def ur5_html(tmp_path_factory):
    d = make_run(tmp_path_factory.mktemp("ur5") / "ur5", arms=("ur5", "ur5"), T=1.0, dt=0.1,
                 N=6, spacing=1.2)
    out = mh.render_run_html(d, fps=10)
    return out, out.read_text()


def test_example_robot_data_meshes_are_inlined_once(ur5_html):
    from mmctl.models import load_arm

    out, html = ur5_html
    nvis = len(load_arm("ur5").visual_model.geometryObjects)
    meshes = [c for c in commands(html, "set_object")
              if c["object"]["object"].get("type") == "_meshfile_object"]
    # the meshes are inside the file (COLLADA text), once: the second arm and the ghost
    # are clones of the first arm's
    assert len(meshes) == nvis
    assert all(m["path"].startswith("/meshcat/formation/arm0_ur5/") for m in meshes)
    assert all("<COLLADA" in m["object"]["object"]["data"] for m in meshes)
    clones = commands(html, "mmctl_clone")
    assert len([c for c in clones if "ghost" not in c]) == nvis
    assert len([c for c in clones if "ghost" in c]) == nvis
    assert not re.search(r"package://|file://|\.dae\"|\.stl\"", html)
    assert remote_urls(html) == []
    assert remote_urls(json.dumps(mh.read_scene_commands(html), default=str)) == []
    clips = animation(html)["animations"]
    assert len(clips) == 3 * 6  # 2 arms + ghost, 6 revolute joints
    assert out.stat().st_size < 8e6


def test_scene_tree_reproduces_pinocchio_placements(ur5_html):
    """Composing the scene's transforms along each geometry's path gives Pinocchio's
    oMg (formation frame) at the shown configuration."""
    import pinocchio as pin
    from mmctl.models import load_arm

    out, _ = ur5_html
    d = out.parent
    snap = d / "snapshot-for-placement-test.html"
    html = mh.render_run_html(d, snap, snapshot_time=0.6).read_text()
    snap.unlink()
    tf = {c["path"]: np.array(c["matrix"]).reshape(4, 4).T for c in commands(html, "set_transform")}

    def world(path):
        parts, T = path.strip("/").split("/"), np.eye(4)
        for k in range(1, len(parts) + 1):
            T = T @ tf.get("/" + "/".join(parts[:k]), np.eye(4))
        return T

    arm = load_arm("ur5")
    data, gdata = arm.model.createData(), pin.GeometryData(arm.visual_model)
    with np.load(d / "trajectory.npz") as z:
        k = int(np.argmin(np.abs(z["t"] - 0.6)))
        q = z["q"][k]
    root = tf["/meshcat/formation"]
    for i in range(2):
        base = ms.pose_to_matrix(json.loads((d / "meta.json").read_text())["base_poses"][i])
        pin.forwardKinematics(arm.model, data, q[i])
        pin.updateGeometryPlacements(arm.model, data, arm.visual_model, gdata)
        for g, oMg in zip(arm.visual_model.geometryObjects, gdata.oMg):
            (path,) = [p for p in tf if p.startswith(f"/meshcat/formation/arm{i}_ur5/")
                       and p.endswith("/" + g.name)]
            assert np.allclose(world(path), root @ base @ oMg.homogeneous, atol=1e-9), g.name


# ---------------------------------------------------------------- headless browser
@pytest.fixture(scope="module")
def chromium():
    if not (os.path.isfile(CHROMIUM) and os.access(CHROMIUM, os.X_OK)):
        pytest.skip(f"{CHROMIUM} not found: install Debian's chromium package "
                    f"(apt-get install -y chromium) to run the browser tests")
    return CHROMIUM


def _unshare_prefix() -> list[str]:
    """Run the browser in a fresh network namespace (no network at all) when allowed."""
    exe = shutil.which("unshare")
    if exe and subprocess.run([exe, "-n", "true"], capture_output=True).returncode == 0:
        return [exe, "-n"]
    return []


def browse(chromium, page: Path, tmp: Path, *, screenshot: Path | None = None,
           budget_ms: int = 4000) -> tuple[str, list[str]]:
    """Load ``page`` from file:// with the network disabled; returns (DOM or "",
    http(s)/ws(s) URLs the page itself requested)."""
    profile = tmp / f"profile-{page.stem}-{time.monotonic_ns()}"
    netlog = tmp / f"netlog-{page.stem}-{time.monotonic_ns()}.json"
    cmd = _unshare_prefix() + [
        chromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
        "--no-first-run", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
        f"--user-data-dir={profile}", "--window-size=800,600", "--hide-scrollbars",
        # no network even without a namespace: every request to a closed local port,
        # every host name unresolvable
        "--proxy-server=http://127.0.0.1:9", "--proxy-bypass-list=<-loopback>",
        "--host-resolver-rules=MAP * ~NOTFOUND", f"--log-net-log={netlog}",
        f"--virtual-time-budget={budget_ms}"]
    cmd += [f"--screenshot={screenshot}"] if screenshot else ["--dump-dom"]
    proc = subprocess.run(cmd + [page.resolve().as_uri()], capture_output=True, timeout=300,
                          text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    shutil.rmtree(profile, ignore_errors=True)
    requested = []
    if netlog.exists():
        log = json.loads(netlog.read_text() or "{}")
        names = {v: k for k, v in log.get("constants", {}).get("logEventTypes", {}).items()}
        for ev in log.get("events", []):
            p = ev.get("params", {})
            # requests the browser makes for itself carry initiator "not an origin";
            # the page's own (file:// = opaque origin) carry "null"
            if names.get(ev["type"]) == "URL_REQUEST_START_JOB" and \
                    re.match(r"(https?|wss?)://", str(p.get("url", ""))) and \
                    p.get("initiator") != "not an origin":
                requested.append(p["url"])
    if screenshot:
        assert screenshot.is_file() and screenshot.stat().st_size > 0
    return proc.stdout, requested


def image(path: Path) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"), dtype=np.int16)


def changed_fraction(a: np.ndarray, b: np.ndarray) -> float:
    """Fraction of pixels that differ clearly, below the overlay line and left of the
    Controls button."""
    region = (slice(24, None), slice(None))
    diff = np.abs(a[region] - b[region]).max(axis=-1)
    return float((diff > 40).mean())


@pytest.mark.browser
def test_browser_detects_page_network_requests(chromium, tmp_path):
    """The request check below is not vacuous: a page that asks for a remote image is
    caught (and gets nothing: the network is off)."""
    page = tmp_path / "leak.html"
    page.write_text('<html><body><img src="https://example.invalid/x.png"></body></html>')
    _, requested = browse(chromium, page, tmp_path, budget_ms=500)
    assert requested == ["https://example.invalid/x.png"]


@pytest.mark.browser
def test_browser_shows_the_arms_offline(chromium, tmp_path):
    d = make_run(tmp_path / "r", arms=("R-1", "R-2"), T=3.0, spacing=4.0)
    page = mh.render_run_html(d, fps=20)
    # the camera the baseline must share: a box around the formation (viewer frame)
    cam = np.array([[-4.0, -1.0, -4.0], [8.0, 1.0, 4.0]])
    arms_html = ms.formation_scene_html(
        *_run_inputs(d), mode="snapshot", snapshot_time=0.0, camera_points=cam, title="t")
    empty_html = ms.formation_scene_html([], [], np.zeros((1, 0, 0)), [0.0],
                                         camera_points=cam, title="t")
    (tmp_path / "arms.html").write_text(arms_html)
    (tmp_path / "empty.html").write_text(empty_html)

    dom, requested = browse(chromium, page, tmp_path)
    assert requested == []
    assert 'data-mmctl-state="ready"' in dom, dom[:300]
    assert 'data-mmctl-actions="6"' in dom and 'data-mmctl-duration="3"' in dom

    shots = {}
    for name in ("arms", "empty"):
        shots[name] = tmp_path / f"{name}.png"
        _, requested = browse(chromium, tmp_path / f"{name}.html", tmp_path,
                              screenshot=shots[name], budget_ms=2500)
        assert requested == []
    arms, empty = image(shots["arms"]), image(shots["empty"])
    # the empty scene is rendered (meshcat's gradient background), not a blank page
    assert empty.std() > 10 and len(np.unique(empty.reshape(-1, 3), axis=0)) > 50, \
        "the empty scene rendered blank: is WebGL (SwiftShader) working in headless Chromium?"
    # and the arms add clearly visible pixels
    frac = changed_fraction(arms, empty)
    assert frac > 0.002, f"only {frac:.4%} of the pixels differ from the empty scene"


@pytest.mark.browser
@pytest.mark.slow            # the offline browser path is test_browser_shows_the_arms_offline
def test_browser_shows_example_robot_data_arms(chromium, tmp_path, ur5_html):
    out, _ = ur5_html
    page = tmp_path / "ur5.html"
    shutil.copy(out, page)
    dom, requested = browse(chromium, page, tmp_path)
    assert requested == []
    assert 'data-mmctl-state="ready"' in dom, dom[:300]
    cam = np.array([[-1.0, -1.0, -0.3], [2.2, 1.0, 1.0]])
    d = out.parent
    (tmp_path / "u.html").write_text(ms.formation_scene_html(
        *_run_inputs(d), mode="snapshot", camera_points=cam, title="t"))
    (tmp_path / "e.html").write_text(ms.formation_scene_html(
        [], [], np.zeros((1, 0, 0)), [0.0], camera_points=cam, title="t"))
    browse(chromium, tmp_path / "u.html", tmp_path, screenshot=tmp_path / "u.png")
    browse(chromium, tmp_path / "e.html", tmp_path, screenshot=tmp_path / "e.png",
           budget_ms=1500)
    frac = changed_fraction(image(tmp_path / "u.png"), image(tmp_path / "e.png"))
    assert frac > 0.002, f"only {frac:.4%} of the pixels differ from the empty scene"


def _run_inputs(d: Path):
    meta = json.loads((d / "meta.json").read_text())
    with np.load(d / "trajectory.npz") as z:
        return meta["arms"], meta["base_poses"], z["q"], z["t"], z["q_L"]


def test_a_large_formation_view_stays_one_small_file(tmp_path):
    """Issue 10: the view of 1000 arms x 10 s stays one offline file under 50 MB: a run
    that logged every arm is thinned to MAX_VIEW_ARMS drawn arms."""
    import json as _json
    from mmctl._io import atomic_save_npz
    from mmctl.viz import meshcat_html as mh
    n, T = 1000, 1001
    t = np.linspace(0.0, 10.0, T)
    q = np.zeros((T, n, 2)) + 0.3 * np.sin(t)[:, None, None]
    meta = {"scenario": "big", "status": "ok", "arms": [f"R-{1 + i % 7}" for i in range(n)],
            "n": n, "dof": 2, "base_poses": [[2.5 * i, 0, 0, 0, 0, 0] for i in range(n)]}
    d = tmp_path / "big"
    d.mkdir()
    atomic_save_npz(d / "trajectory.npz", {"t": t, "q": q, "q_L": np.zeros((T, 2))})
    (d / "meta.json").write_text(_json.dumps(meta))
    out = mh.render_run_html(d, fps=20)
    size = out.stat().st_size
    assert size < 50e6, size
    html = out.read_text()
    assert f"{mh.MAX_VIEW_ARMS} of {n} logged arms drawn" in html
    assert mh.html_remote_urls(html) == []


# --------------------------------------------- issue 21: a view that always shows the arms
THREE_LINK = Path(__file__).resolve().parents[1] / "examples" / "three_link.urdf"


def _viewer_box(poses, arm, reach):
    """Bounding box, in the viewer's frame before the centring shift, of the bases grown
    by the reach (the formation's box)."""
    T_root = ms._upright(arm)
    P = np.array([(T_root @ ms.pose_to_matrix(p))[:3, 3] for p in poses])
    return P.min(axis=0) - reach, P.max(axis=0) + reach


def test_a_urdf_without_visuals_is_drawn_as_its_skeleton():
    from mmctl.models import load_arm
    from mmctl.viz.scene_extras import arm_reach
    arm = load_arm(str(THREE_LINK))
    assert len(arm.visual_model.geometryObjects) == 0          # the premise
    poses = [[0, 0, 0, 0, 0, 0], [3, 0, 0, 0, 0, 0]]
    with pytest.warns(ms.ViewWarning, match=r"arm three_link: 3 of 3 links have no "
                                            r"<visual>; drawing their kinematic skeleton"):
        html = ms.formation_scene_html([str(THREE_LINK)] * 2, poses, np.zeros((2, 2, 3)),
                                       [0.0, 1.0], np.zeros((2, 3)))
    objs = {c["path"]: c["object"] for c in commands(html, "set_object")}
    for i in range(2):
        root = f"/meshcat/formation/arm{i}_three_link"
        mine = [p for p in objs if p.startswith(root + "/")]
        # per moving link a joint sphere, a cylinder to the next joint (or the tool
        # frame) and an end sphere; a sphere for the base
        assert len(mine) == 3 * 3 + 1, mine
        cyl = [objs[p] for p in mine if "skeleton_link" in p]
        lengths = sorted(o["geometries"][0]["height"] for o in cyl)
        assert lengths == pytest.approx([0.3, 0.4, 0.5])       # the URDF's link lengths
        # each piece hangs under its joint node, so it moves with the animation
        assert f"{root}/joint1/joint2/mmctl_skeleton_link2_0" in mine
    # the ghost (leader reference) gets the skeleton too, translucent
    ghost = [c for c in commands(html, "mmctl_clone") if c["dst"].startswith(
        "/meshcat/formation/leader_ghost/")]
    assert len(ghost) == 10 and all(c["ghost"]["opacity"] < 1 for c in ghost)
    # the camera looks at a point inside the formation's box
    (cam,) = commands(html, "mmctl_camera_target")
    lo, hi = _viewer_box(poses, arm, arm_reach(arm.model))
    c = np.array(cam["center_viewer"])
    assert np.all(c >= lo - 1e-9) and np.all(c <= hi + 1e-9), (c, lo, hi)
    assert cam["target"] == [0.0, 0.0, 0.0]
    tf = {x["path"]: np.array(x["matrix"]).reshape(4, 4).T for x in commands(html, "set_transform")}
    assert np.allclose(tf["/meshcat/formation"][:3, 3], -ms._upright(arm)[:3, :3] @ np.zeros(3)
                       - c)                                    # the centre is moved to 0


def test_arms_with_visuals_get_no_skeleton_and_no_warning(recwarn):
    html = ms.formation_scene_html(["R-1"], [[0] * 6], np.zeros((1, 1, 2)), [0.0])
    assert not [w for w in recwarn if issubclass(w.category, ms.ViewWarning)]
    assert "mmctl_skeleton" not in json.dumps(commands(html, "set_object"))


def test_view_labels_arms_and_draws_one_line_per_graph_edge(tmp_path):
    """The paper graph of meta.json: one line object per edge (a_ij != 0) and per pinned
    follower (leader -> i), a leader marker, one label per arm with its id and name."""
    import re as _re
    A = [[0, 0, 0, 0, 0, 0, 0], [1, 0, 0, 0, 1, 0, 0], [0, 1, 0, 0, 0, 0, 0],
         [0, 0, 0, 0, 0, 0, 0], [0, 1, 0, 1, 0, 0, 0], [0, 0, 0, 0, 1, 0, 0],
         [0, 0, 1, 0, 0, 1, 0]]
    b = [1, 0, 0, 1, 0, 0, 0]
    arms = tuple(f"R-{k}" for k in range(1, 8))
    d = make_run(tmp_path / "paper", arms=arms, T=1.0, spacing=6.0)
    meta = json.loads((d / "meta.json").read_text())
    meta["graph"] = {"adjacency": A, "pinned": b}
    (d / "meta.json").write_text(json.dumps(meta))
    html = mh.render_run_html(d).read_text()
    paths = [c["path"] for c in commands(html, "set_object")]
    lines = [c for c in commands(html, "set_object") if c["path"].startswith(
        "/meshcat/formation/graph/") and c["object"]["object"]["type"] == "Line"]
    n_edges = int(np.count_nonzero(A)) + int(np.count_nonzero(b))
    assert len(lines) == n_edges == 10
    got = {_re.sub(r".*/", "", c["path"]) for c in lines}
    want = {f"edge_{j}_to_{i}" for i in range(7) for j in range(7) if A[i][j]} | \
        {f"leader_to_{i}" for i in range(7) if b[i]}
    assert got == want
    # each line starts at its sender's base and ends (before its arrow head) at the
    # receiver's: positions in the formation frame, lifted a little
    bases = np.array(meta["base_poses"])[:, :3]
    for c in lines:
        m = _re.search(r"edge_(\d)_to_(\d)", c["path"])
        pts = np.array(c["object"]["geometries"][0]["data"]["attributes"]["position"]["array"],
                       dtype=float).reshape(-1, 3)
        if m:
            j, i = int(m[1]), int(m[2])
            assert np.linalg.norm(pts[0] - bases[j]) < 0.2
            assert np.linalg.norm(pts[-2] - bases[i]) < 0.2        # the arrow tip
            assert np.allclose(pts[-2], pts[23])                  # = the arc's end
    assert "/meshcat/formation/graph/leader" in paths
    labels = [p for p in paths if p.startswith("/meshcat/formation/labels/")]
    assert len(labels) == 7
    sprite = next(c for c in commands(html, "set_object") if c["path"].endswith("labels/arm0"))
    assert sprite["object"]["object"]["type"] == "Sprite"
    assert sprite["object"]["images"][0]["url"].startswith("data:image/png;base64,")
    # with no graph in meta.json there are no lines
    d2 = make_run(tmp_path / "nograph", arms=("R-1", "R-2"), T=1.0)
    assert "/graph/" not in json.dumps([c["path"] for c in commands(
        mh.render_run_html(d2).read_text(), "set_object")])


def test_cli_view_warns_in_one_line_for_a_urdf_without_visuals(tmp_path, capsys):
    import mmctl.cli as cli
    d = make_run(tmp_path / "r", arms=(str(THREE_LINK),), T=1.0, N=3)
    code = cli.main(["view", str(d), "--quiet"])
    _, err = capsys.readouterr()
    assert code == 0
    assert err.splitlines()[0] == ("mmctl view: warning: arm three_link: 3 of 3 links have no "
                           "<visual>; drawing their kinematic skeleton")
