"""The offline page of a Meshcat view: an in-process recording meshcat window (no
server, no socket), the recorded commands packed (msgpack, gzip, base64) with meshcat's
viewer script into one self-contained HTML file, and readers of such a file (its
commands, any remote URL it would fetch). The scene itself is built by
:mod:`mmctl.viz.meshcat_scene`."""
from __future__ import annotations

import base64
import contextlib
import gzip
import html as html_lib
import json
import struct
import warnings
from pathlib import Path
from typing import Sequence

import numpy as np

from ..errors import MmctlError

__all__ = ["RecordingWindow", "recording_visualizer", "build_html", "read_scene_commands",
           "html_remote_urls", "import_meshcat", "scene_entries"]

_F32 = 0x17  # msgpack ext code meshcat's viewer decodes as Float32Array


# --------------------------------------------------------------------------------------
# in-process meshcat window


class RecordingWindow:
    """Drop-in for :class:`meshcat.visualizer.ViewerWindow` that needs no server.

    ``meshcat.Visualizer(window=RecordingWindow())`` sends its commands here; they are
    kept in order (as msgpack, exactly what the server would forward to a browser) and
    :meth:`get_scene` (what ``Visualizer.static_html()`` calls) packs them into one
    self-contained HTML page. Extension commands (``mmctl_clone``) go through
    :meth:`send_extension`.
    """

    server_proc = None
    zmq_url = None
    web_url = None

    def __init__(self, *, title: str = "mmctl formation", overlay: str = "",
                 compress: bool = True):
        self.entries: list[tuple[int, bytes]] = []
        self.title = title
        self.overlay = overlay
        self.compress = compress
        self.closed = False

    # -- the ViewerWindow interface used by meshcat.Visualizer / pinocchio ------------
    def send(self, command) -> None:
        import umsgpack

        self.entries.append((0, umsgpack.packb(command.lower())))

    def send_extension(self, payload: dict) -> None:
        self.entries.append((1, json.dumps(payload, separators=(",", ":")).encode()))

    def get_scene(self) -> str:
        return build_html(self.entries, title=self.title, overlay=self.overlay,
                          compress=self.compress)

    def close(self) -> None:
        self.closed = True

    def open(self):  # pragma: no cover - nothing to open
        raise MmctlError("a RecordingWindow has no server to open; write the HTML instead")

    def wait(self):  # pragma: no cover
        raise MmctlError("a RecordingWindow has no browser connection to wait for")

    def get_image(self):  # pragma: no cover
        raise MmctlError("a RecordingWindow cannot capture images; use a headless browser")

    def __repr__(self) -> str:
        return f"<RecordingWindow: {len(self.entries)} commands>"


def import_meshcat():
    """``import meshcat`` without its pyzmq-17 ``zmq.eventloop.ioloop`` deprecation
    warning (meshcat imports its server module eagerly; nothing here uses it)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"zmq\.eventloop\.ioloop is deprecated",
                                category=DeprecationWarning)
        import meshcat
        import meshcat.animation  # noqa: F401
    return meshcat


@contextlib.contextmanager
def recording_visualizer(**window_kwargs):
    """``with recording_visualizer() as vis:`` a server-less ``meshcat.Visualizer``
    (the window is closed on exit, also on an exception)."""
    meshcat = import_meshcat()

    window = RecordingWindow(**window_kwargs)
    vis = meshcat.Visualizer(window=window)
    try:
        yield vis
    finally:
        window.close()


def _main_js() -> str:
    meshcat = import_meshcat()

    path = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
    return path.read_text(encoding="utf-8")


_LOADER_JS = r"""
(function () {
  "use strict";
  var root = document.documentElement;
  var statusEl = document.getElementById("mmctl-status");
  function fail(e) {
    root.dataset.mmctlState = "error";
    root.dataset.mmctlError = String(e && e.message || e);
    statusEl.textContent = "mmctl: could not build the scene: " + root.dataset.mmctlError;
    statusEl.style.display = "block";
    if (window.console) console.error(e);
  }
  function splitPath(p) { return p.split("/").filter(function (x) { return x.length > 0; }); }
  function styleGhost(obj, ghost) {
    obj.traverse(function (o) {
      if (!o.material) return;
      var mk = function (m) {
        if (Array.isArray(m)) return m.map(mk);
        if (!m || typeof m.clone !== "function") return m;
        m = m.clone();
        m.transparent = true; m.opacity = ghost.opacity; m.depthWrite = false;
        m.polygonOffset = true; m.polygonOffsetFactor = -1; m.polygonOffsetUnits = -1;
        if (m.color) m.color.setRGB(ghost.color[0], ghost.color[1], ghost.color[2]);
        if (m.map) m.map = null;
        m.needsUpdate = true;
        return m;
      };
      o.material = Array.isArray(o.material) ? o.material.map(mk) : mk(o.material);
      o.castShadow = false;
    });
  }
  function extension(viewer, cmd, pending) {
    if (cmd.type === "mmctl_clone") {
      var src = viewer.scene_tree.find(splitPath(cmd.src).concat(["<object>"])).object;
      if (!src.isMesh && src.children.length === 0) { pending.push(cmd); return; }
      var obj = src.clone(true);
      if (cmd.ghost) styleGhost(obj, cmd.ghost);
      viewer.set_object(splitPath(cmd.dst), obj);
    } else if (cmd.type === "mmctl_camera_target") {
      viewer.controls.target.set(cmd.target[0], cmd.target[1], cmd.target[2]);
      viewer.controls.update();
      viewer.set_dirty();
    } else {
      throw new Error("unknown mmctl command " + cmd.type);
    }
  }
  function decodeBase64(b64) {
    var bin = atob(b64), n = bin.length, out = new Uint8Array(n);
    for (var i = 0; i < n; i++) out[i] = bin.charCodeAt(i);
    return out;
  }
  function run(viewer, bytes) {
    var dv = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
    var off = 0, count = 0, pending = [], dec = new TextDecoder();
    while (off < bytes.length) {
      var kind = dv.getUint8(off), len = dv.getUint32(off + 1, true);
      off += 5;
      var chunk = bytes.slice(off, off + len);
      off += len;
      if (kind === 0) viewer.handle_command_bytearray(chunk);
      else extension(viewer, JSON.parse(dec.decode(chunk)), pending);
      count++;
    }
    var tries = 0;
    function retry() {  // clones whose source loads asynchronously (textures)
      var again = pending; pending = [];
      again.forEach(function (c) { extension(viewer, c, pending); });
      if (pending.length && ++tries < 50) { setTimeout(retry, 100); return; }
      if (pending.length) { fail(new Error(pending.length + " geometries never loaded")); return; }
      root.dataset.mmctlState = "ready";
    }
    root.dataset.mmctlCommands = String(count);
    root.dataset.mmctlActions = String(viewer.animator.actions.length);
    root.dataset.mmctlDuration = String(viewer.animator.duration);
    viewer.set_dirty();
    retry();
  }
  try {
    var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
    window.viewer = viewer;
    var el = document.getElementById("mmctl-scene");
    var bytes = decodeBase64(el.textContent.replace(/\s+/g, ""));
    if (el.dataset.encoding === "gzip") {
      if (typeof DecompressionStream === "undefined") {
        throw new Error("this browser has no DecompressionStream (gzip); use a current browser " +
                        "or write the file with compress=False");
      }
      var stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("gzip"));
      new Response(stream).arrayBuffer().then(function (buf) {
        try { run(viewer, new Uint8Array(buf)); } catch (e) { fail(e); }
      }, fail);
    } else {
      run(viewer, bytes);
    }
  } catch (e) { fail(e); }
})();
"""

_PAGE = """<!DOCTYPE html>
<html data-mmctl-state="loading">
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
  body {{ margin: 0; }}
  #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
  #mmctl-overlay {{ position: absolute; left: 8px; top: 6px; font: 12px sans-serif;
                    color: #fff; text-shadow: 0 0 3px #000; pointer-events: none; }}
  #mmctl-status {{ display: none; position: absolute; left: 8px; bottom: 8px; padding: 6px;
                   font: 14px sans-serif; color: #fff; background: #a00; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="mmctl-overlay">{overlay}</div>
<div id="mmctl-status"></div>
<script type="application/octet-stream" id="mmctl-scene" data-encoding="{encoding}">
{payload}
</script>
<script>
{mainjs}
</script>
<script>
{loader}
</script>
</body>
</html>
"""


def build_html(entries: Sequence[tuple[int, bytes]], *, title: str = "mmctl formation",
               overlay: str = "", compress: bool = True) -> str:
    """Pack recorded commands and the inlined viewer into one HTML page."""
    blob = b"".join(struct.pack("<BI", kind, len(data)) + data for kind, data in entries)
    if compress:
        blob = gzip.compress(blob, compresslevel=6, mtime=0)
    b64 = base64.b64encode(blob).decode("ascii")
    payload = "\n".join(b64[i:i + 4096] for i in range(0, len(b64), 4096))
    mainjs = _main_js()
    if "</script" in mainjs.lower():  # pragma: no cover - would break the inlining
        raise MmctlError("meshcat's main.min.js contains '</script' and cannot be inlined")
    return _PAGE.format(title=html_lib.escape(title), overlay=overlay,
                        encoding="gzip" if compress else "raw", payload=payload,
                        mainjs=mainjs, loader=_LOADER_JS)


# --------------------------------------------------------------------------------------
# geometry helpers


def scene_entries(html: str) -> list[tuple[int, bytes]]:
    """The entries packed into an HTML page written here, as recorded: (0, one meshcat
    command as msgpack bytes) or (1, one ``mmctl_clone`` extension command as JSON
    bytes), in order."""
    import re

    m = re.search(r'<script type="application/octet-stream" id="mmctl-scene" '
                  r'data-encoding="(\w+)">\s*(.*?)\s*</script>', html, flags=re.S)
    if m is None:
        raise MmctlError("no mmctl scene payload in this HTML")
    blob = base64.b64decode("".join(m.group(2).split()))
    if m.group(1) == "gzip":
        blob = gzip.decompress(blob)
    out, off = [], 0
    while off < len(blob):
        kind, size = struct.unpack_from("<BI", blob, off)
        off += 5
        out.append((kind, blob[off:off + size]))
        off += size
    return out


def read_scene_commands(html: str) -> list[dict]:
    """Decode the command stream packed into an HTML page written here: a list of
    dicts (meshcat commands as msgpack-decoded, float32 arrays as numpy arrays;
    ``mmctl_clone`` extension commands as JSON). For tests and debugging."""
    import umsgpack

    hooks = {_F32: lambda ext: np.frombuffer(ext.data, dtype="<f4")}
    return [umsgpack.unpackb(chunk, ext_handlers=hooks) if kind == 0
            else json.loads(chunk.decode()) for kind, chunk in scene_entries(html)]


def html_remote_urls(html: str) -> list[str]:
    """Every ``http(s)://`` / protocol-relative URL in ``src``/``href`` attributes,
    ``url(...)``, ``import``/``fetch`` calls or ``<script src>`` of ``html`` (the
    XML/XHTML namespace strings inside the viewer script are not fetched and not
    listed)."""
    import re

    pats = [r"""(?:src|href)\s*=\s*["']?\s*((?:https?:)?//[^"'\s>]+)""",
            r"""url\(\s*["']?((?:https?:)?//[^"')\s]+)""",
            r"""(?:fetch|import)\s*\(\s*["']((?:https?:)?//[^"']+)""",
            r"""@import\s+["']((?:https?:)?//[^"']+)"""]
    found: list[str] = []
    for p in pats:
        found += re.findall(p, html, flags=re.IGNORECASE)
    return found
