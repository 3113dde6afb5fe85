"""A live Meshcat view: a ``meshcat.Visualizer`` on a meshcat server started here.

::

    vis = start_live_visualizer(timeout=10.0)   # or LiveViewError: use the offline page
    replay_scene(vis, formation_html)           # the scene of an offline page, live
    vis.url()                                   # http://127.0.0.1:7000/static/
    vis.window.close()                          # stops the server

The server is meshcat's own ZeroMQ/web bridge (``meshcat.servers.zmqserver``), run in
a child process with both of its sockets on the loopback interface only: ZeroMQ on
``tcp://127.0.0.1:6000+`` (meshcat's default host) and the web server, which meshcat
would open on every interface, bound to 127.0.0.1. Nothing here can hang: the server
must report its URLs within ``timeout`` seconds (else it is killed and
:class:`LiveViewError` raised), and every request to it has the same timeout.

:func:`replay_scene` sends the command stream of a page written by
:mod:`mmctl.viz.meshcat_scene` (:func:`mmctl.viz.page.scene_entries`) to the live
server. The page's two extension commands are resolved here: ``mmctl_clone`` re-sends
the source's ``set_object`` at the destination path (a ghost with its colour and
opacity), ``mmctl_camera_target`` (the orbit target) has no counterpart in meshcat's
server protocol and is skipped (the camera's position is sent).
"""
from __future__ import annotations

import atexit
import time
import queue
import subprocess
import sys
import threading

from ..errors import MmctlError
from .page import import_meshcat, scene_entries

__all__ = ["LiveViewError", "start_live_visualizer", "replay_scene"]

#: the server: meshcat's bridge with its web server bound to the loopback interface
_SERVER = r"""
import sys
import warnings
warnings.simplefilter("ignore")
import tornado.web
from meshcat.servers import zmqserver

_listen = tornado.web.Application.listen
def _loopback_listen(self, port, address="", **kwargs):
    return _listen(self, port, address="127.0.0.1", **kwargs)
tornado.web.Application.listen = _loopback_listen

bridge = zmqserver.ZMQWebSocketBridge(host="127.0.0.1")
print("zmq_url=" + bridge.zmq_url, flush=True)
print("web_url=" + bridge.web_url, flush=True)
bridge.run()
"""


class LiveViewError(MmctlError):
    """No live Meshcat view: the server did not start, or stopped answering."""


def _read_urls(proc: subprocess.Popen, timeout: float) -> dict[str, str]:
    lines: queue.Queue = queue.Queue()

    def reader():                       # drains stdout for the server's whole life
        for raw in proc.stdout:
            lines.put(raw.decode("utf-8", "replace").strip())
        lines.put(None)

    threading.Thread(target=reader, daemon=True, name="meshcat-server-stdout").start()
    urls: dict[str, str] = {}
    deadline = time.monotonic() + timeout
    while len(urls) < 2:
        left = deadline - time.monotonic()
        if left <= 0:
            raise LiveViewError(f"the meshcat server gave no URLs within {timeout:g} s")
        try:
            line = lines.get(timeout=left)
        except queue.Empty:
            continue
        if line is None:
            raise LiveViewError(f"the meshcat server exited (code {proc.wait()}) before "
                                f"giving its URLs")
        for key in ("zmq_url", "web_url"):
            if line.startswith(key + "="):
                urls[key] = line.split("=", 1)[1]
    return urls


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def start_live_visualizer(timeout: float = 10.0):
    """A ``meshcat.Visualizer`` connected to a meshcat server started for it (loopback
    only); ``vis.window.close()`` stops the server (it is also stopped at exit). Raises
    :class:`LiveViewError` if the server does not start and answer within ``timeout``
    seconds (then nothing is left running)."""
    meshcat = import_meshcat()
    import zmq
    from meshcat.visualizer import ViewerWindow

    try:
        proc = subprocess.Popen([sys.executable, "-u", "-c", _SERVER], stdin=subprocess.DEVNULL,
                                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                start_new_session=True)
    except OSError as exc:
        raise LiveViewError(f"cannot start the meshcat server: {exc}") from None
    try:
        urls = _read_urls(proc, timeout)
    except BaseException:
        _stop(proc)
        raise
    atexit.register(_stop, proc)
    ms = max(1, int(1000 * timeout))

    class LiveWindow(ViewerWindow):
        """meshcat's window on the server above, with bounded requests."""

        def __init__(self):             # not ViewerWindow's: it would start its own
            self.server_proc = proc
            self.zmq_url = urls["zmq_url"]
            self.web_url = urls["web_url"]
            self.connect_zmq()

        def connect_zmq(self):
            self.zmq_socket = self.context.socket(zmq.REQ)
            for opt in (zmq.RCVTIMEO, zmq.SNDTIMEO):
                self.zmq_socket.setsockopt(opt, ms)
            self.zmq_socket.setsockopt(zmq.LINGER, 0)
            self.zmq_socket.connect(self.zmq_url)

        def request(self, frames: list[bytes]) -> bytes:
            """Send one request (multipart) and return the server's reply."""
            try:
                self.zmq_socket.send_multipart(frames)
                return self.zmq_socket.recv()
            except zmq.Again:
                self.close()
                raise LiveViewError(f"the meshcat server did not answer within "
                                    f"{timeout:g} s (stopped)") from None

        def send(self, command):
            import umsgpack
            data = command.lower()
            self.request([data["type"].encode(), data["path"].encode(), umsgpack.packb(data)])

        def request_web_url(self):
            return self.request([b"url"]).decode("utf-8")

        def close(self):
            self.zmq_socket.close(linger=0)
            _stop(proc)

    window = LiveWindow()
    window.request_web_url()            # the server answers (bounded), or LiveViewError
    return meshcat.Visualizer(window=window)


def _ghost_materials(obj: dict, ghost: dict) -> None:
    r, g, b = (min(255, max(0, round(255 * c))) for c in ghost["color"])
    for m in obj.get("materials", []):
        m.update(color=(r << 16) | (g << 8) | b, opacity=float(ghost["opacity"]),
                 transparent=True, depthWrite=False)
        m.pop("map", None)


def replay_scene(vis, html: str) -> dict[str, int]:
    """Send the scene of an offline page (``formation_scene_html``, ``formation.html``)
    to the live visualizer ``vis`` of :func:`start_live_visualizer`. Returns counts:
    ``sent`` (meshcat commands, clones included), ``cloned``, ``skipped`` (extension
    commands the server protocol has no counterpart for)."""
    import json

    import umsgpack

    window = vis.window
    objects: dict[str, dict] = {}
    counts = {"sent": 0, "cloned": 0, "skipped": 0}
    for kind, chunk in scene_entries(html):
        if kind == 0:
            cmd = umsgpack.unpackb(chunk)           # float32 tracks stay msgpack Ext
            if cmd["type"] == "set_object":
                objects[cmd["path"]] = cmd
            window.request([cmd["type"].encode(), cmd["path"].encode(), chunk])
            counts["sent"] += 1
            continue
        ext = json.loads(chunk.decode())
        src = objects.get(ext.get("src")) if ext.get("type") == "mmctl_clone" else None
        if src is None:
            counts["skipped"] += 1
            continue
        clone = umsgpack.unpackb(umsgpack.packb(src))   # a deep copy
        clone["path"] = ext["dst"]
        if ext.get("ghost"):
            _ghost_materials(clone["object"], ext["ghost"])
        objects[clone["path"]] = clone
        window.request([b"set_object", clone["path"].encode(), umsgpack.packb(clone)])
        counts["sent"] += 1
        counts["cloned"] += 1
    return counts
