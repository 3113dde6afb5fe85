"""Visualisation: Meshcat views of a formation as self-contained offline HTML.

Public API (imported lazily, so ``import mmctl.viz`` does not load meshcat):

* :func:`formation_scene_html` - arms, base poses and joint trajectories -> HTML string
  (:mod:`~mmctl.viz.meshcat_scene`)
* :func:`render_run_html` - a result folder -> ``formation.html`` (written atomically;
  :mod:`~mmctl.viz.meshcat_html`)
* :class:`RecordingWindow` - the server-less meshcat window both are built on
"""
from __future__ import annotations

__all__ = ["formation_scene_html", "render_run_html", "RecordingWindow", "ResultFolderError",
           "recording_visualizer", "read_scene_commands", "select_frames"]


def __getattr__(name: str):
    if name == "formation_scene_html":
        from . import meshcat_scene

        return meshcat_scene.formation_scene_html
    if name in __all__:
        from . import meshcat_html

        return getattr(meshcat_html, name)
    raise AttributeError(f"module 'mmctl.viz' has no attribute {name!r}")
