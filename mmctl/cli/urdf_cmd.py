"""``mmctl urdf``: regenerate the Table-2 URDFs (R-1 .. R-7) with the yourdfpy generator."""
from __future__ import annotations

import argparse
from pathlib import Path

from .._io import check_folder
from . import command


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = command(
        subparsers, "urdf", help="regenerate the Table-2 URDFs (R-1..R-7)",
        description="Write R-1.urdf .. R-7.urdf, the paper's seven planar 2-link arms of "
                    "Table 2, into DIR (yourdfpy generator; the same bytes every time).",
        examples=["mmctl urdf                      # into ./urdf/",
                  "mmctl urdf --out /tmp/arms",
                  "mmctl urdf --check             # exit 1 if ./urdf/ differs"])
    p.add_argument("--out", metavar="DIR", default="urdf",
                   help="output folder (default urdf/)")
    p.add_argument("--package", action="store_true",
                   help="also refresh the copies shipped in the mmctl package (mmctl/urdf/)")
    p.add_argument("--check", action="store_true",
                   help="write nothing; exit 1 if a file in DIR differs from the generator")
    p.set_defaults(func=run)
    return p

def _stale(directory: Path) -> list[Path]:
    from ..models.table2 import TABLE2
    from ..models.urdf import table2_urdf_string
    stale = []
    for name in TABLE2:
        path = directory / f"{name}.urdf"
        try:
            same = path.read_text(encoding="utf-8") == table2_urdf_string(name)
        except OSError:
            same = False
        if not same:
            stale.append(path)
    return stale


def run(args: argparse.Namespace) -> int:
    from ..models.urdf import package_urdf_dir, write_table2_urdfs
    dirs = [Path(args.out)] + ([package_urdf_dir()] if args.package else [])
    if args.check:
        stale = [p for d in dirs for p in _stale(d)]
        for p in stale:
            print(f"differs from the generator: {p}")
        if not stale:
            print(f"up to date: {', '.join(str(d) for d in dirs)}")
        return 1 if stale else 0
    check_folder(args.out)                       # before writing anything
    for d in dirs:
        for path in write_table2_urdfs(d):
            print(path)
    return 0
