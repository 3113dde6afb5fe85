"""``mmctl view RESULT_DIR [--out FILE.html] [--fps N] [--snapshot T]``: a saved run as
one self-contained Meshcat HTML file (opens offline from file://, no server)."""
from __future__ import annotations

import math
import sys
import time
import warnings
from pathlib import Path

from .._checks import path_problem
from .._io import MARKER, check_out_file
from ..errors import ParameterError
from . import command


def add_parser(sub) -> None:
    p = command(
        sub, "view", help="write a saved run as a self-contained Meshcat HTML animation",
        description="Turn a result folder (meta.json + trajectory.npz) into ONE HTML file "
                    "holding a Meshcat animation of the whole run (or, with --snapshot, a "
                    "still scene): every script and mesh inlined, playable offline from "
                    "file:// with no server and no network. The leader's reference (q_L) is "
                    "drawn as a translucent ghost of the first arm.",
        examples=["mmctl view results/paper",
                  "mmctl view results/paper --fps 10 --out paper.html",
                  "mmctl view results/paper --snapshot 120      # one still scene at t = 120 s"])
    p.add_argument("result_dir", metavar="DIR", help="a result folder written by mmctl run")
    p.add_argument("--out", metavar="FILE.html",
                   help="output file (default DIR/formation.html, or "
                        "DIR/formation_t<T>s.html with --snapshot)")
    p.add_argument("--fps", type=_number, default=20.0, metavar="N",
                   help="animation frames per second of run time (default 20; the logged "
                        "samples nearest to each frame time are used)")
    p.add_argument("--snapshot", type=_number, default=None, metavar="S",
                   help="write a still scene at run time S (seconds) instead of the animation")
    p.add_argument("--ghost", choices=("first", "all", "none"), default="first",
                   help="where the leader's ghost arm is drawn: at the first arm's base "
                        "(default), at every base, or not at all")
    p.add_argument("--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(func=run)

def _number(text: str) -> float:
    """argparse type: a float (range checks, with their own messages, come later)."""
    try:
        return float(text)
    except ValueError:
        import argparse

        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None


def run(args) -> int:
    from ..viz.meshcat_html import MAX_FPS, default_output, render_run_html
    from ..viz.meshcat_scene import ViewWarning

    fps = args.fps
    if not math.isfinite(fps) or fps <= 0 or fps > MAX_FPS:
        raise ParameterError(f"--fps must be in (0, {MAX_FPS:g}], got {fps:g}")
    if args.out is not None:
        if args.out.strip() and not path_problem(args.out) and Path(args.out).is_dir():
            raise ParameterError(f"--out {args.out} is a folder; give a file name such as "
                                 f"{Path(args.out) / 'formation.html'}")
        check_out_file(args.out)
    elif not path_problem(args.result_dir) and Path(args.result_dir).is_dir():
        check_out_file(default_output(args.result_dir, args.snapshot),
                       option="the default output (--out)")
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ViewWarning)
        out = render_run_html(args.result_dir, out=args.out, fps=fps,
                              snapshot_time=args.snapshot, ghost=args.ghost)
    for w in caught:           # one line each (arms drawn as their skeleton)
        if issubclass(w.category, ViewWarning):
            print(f"mmctl view: warning: {w.message}", file=sys.stderr)
        else:  # pragma: no cover - someone else's warning: pass it on
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    folder = Path(args.result_dir)
    if not (folder / MARKER).is_file():
        print(f"mmctl view: warning: {folder} has no {MARKER} marker: the run was not saved "
              f"completely (interrupted, or not written by mmctl run)", file=sys.stderr)
    if not args.quiet:
        kind = "snapshot" if args.snapshot is not None else "animation"
        size = out.stat().st_size / 1e6
        print(f"mmctl view: wrote {kind} {out} ({size:.1f} MB, "
              f"{time.perf_counter() - t0:.1f} s); open it in a browser (works offline)",
              file=sys.stdout)
    return 0
