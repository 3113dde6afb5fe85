"""``mmctl scenarios [NAME]``: the shipped scenarios with their descriptions, or one
of them as its TOML text (a starting point for ``extends = "NAME"``)."""
from __future__ import annotations

import sys

from . import command


def add_parser(sub) -> None:
    from ..sim.scenario_merge import BUILTIN
    p = command(
        sub, "scenarios", help="list the shipped scenarios, or print one",
        description="Without NAME: every scenario shipped with mmctl and its description. "
                    "With NAME: that scenario's TOML file, to read or to start from. A "
                    "file of your own can begin with extends = \"NAME\" and hold only the "
                    "keys that differ (docs/scenarios.md).",
        examples=["mmctl scenarios                       # name and description of each",
                  "mmctl scenarios any-arm               # its TOML: every key you can change",
                  "mmctl run any-arm --set qppc.Ta=10    # or change one key"])
    p.add_argument("name", nargs="?", metavar="NAME",
                   help=f"one of {', '.join(BUILTIN)}")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..errors import ScenarioError
    from ..sim.scenario_merge import BUILTIN, builtin_path, shipped_scenarios
    if args.name is not None:
        if args.name not in BUILTIN:
            raise ScenarioError(f"unknown scenario {args.name!r} (shipped: "
                                f"{', '.join(BUILTIN)})")
        sys.stdout.write(builtin_path(args.name).read_text(encoding="utf-8"))
        return 0
    rows = shipped_scenarios()
    width = max(len(n) for n, _ in rows)
    for name, desc in rows:
        print(f"{name:<{width}}  {desc}")
    print(f"\n(files in {builtin_path(BUILTIN[0]).parent}; mmctl scenarios NAME prints one)")
    return 0
