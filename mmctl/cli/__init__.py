"""The ``mmctl`` command line.

Each sub-command lives in its own module ``mmctl.cli.<name>_cmd`` exposing
``add_parser(subparsers)`` (which registers the sub-parser and sets ``func``) and the
function it points to, ``run(args) -> int``. Errors that mmctl raises on purpose
(:class:`mmctl.errors.MmctlError`) are printed as one line on stderr with exit code 2
(as are argparse's usage errors: an unknown option, a missing COMMAND); Ctrl-C exits
130 with "interrupted"; a closed pipe (``mmctl model ur5 | head -1``) exits 141
quietly; anything else is a bug and keeps its traceback.
"""
from __future__ import annotations

import argparse
import importlib
import math
import os
import sys

from ..errors import MmctlError

#: sub-command modules, in the order ``mmctl --help`` lists them
COMMANDS = ("urdf", "validate", "model", "run", "bench", "compare", "sweep", "view",
            "robustness")


def finite_number(text: str) -> float:
    """argparse type: a finite float, with the message the CLI prints on a bad value."""
    try:
        x = float(text)
    except ValueError:
        x = math.nan
    if not math.isfinite(x):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return x


def add_scheduler_options(p: argparse.ArgumentParser, default: str) -> None:
    """``--scheduler ADDRESS`` and ``--security FILE`` (``sweep``, ``compare``)."""
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="submit the runs to an existing Dask scheduler, tls://HOST:8786 "
                        f"(with --security) or tcp://HOST:8786 (default: {default})")
    p.add_argument("--security", metavar="FILE",
                   help="TOML with ca_file, cert and key (paths relative to it) for a "
                        "tls:// --scheduler: mutual TLS, encryption required "
                        "(docs/campaigns.md, 'On a shared network')")


def check_scheduler(args):
    """The ``distributed.security.Security`` of ``--scheduler`` / ``--security``
    (None: Dask's configuration), checked before any work
    (:func:`mmctl.campaign.security.scheduler_security`); prints its warning for a
    plain ``tcp://`` address that is not a loopback one."""
    from ..campaign.security import scheduler_security
    security, warning = scheduler_security(args.scheduler, args.security)
    if warning:
        print(f"mmctl {args.command}: warning: {warning}", file=sys.stderr)
    return security


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mmctl",
        description="Model-driven fault-tolerant cooperative control of multiple robot arms.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = False          # checked in main(), after unknown options
    for name in COMMANDS:
        importlib.import_module(f"mmctl.cli.{name}_cmd").add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    try:
        return _main(argv)
    except BrokenPipeError:
        # the reader went away (``| head``): stop quietly, and keep Python from
        # complaining again when it flushes stdout at exit
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), sys.stdout.fileno())
        return 141


def _main(argv: list[str] | None) -> int:
    args_in = sys.argv[1:] if argv is None else list(argv)
    for k, a in enumerate(args_in, start=1):
        if "\x00" in a:        # no path or value can hold one; refuse before anything
            print(f"mmctl: error: argument {k} ({a!r}) contains a NUL character",
                  file=sys.stderr)
            return 2
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:
        unknown = [a for a in extra if a.startswith("-")] or extra
        what = "option" if unknown[0].startswith("-") else "argument"
        prog = f"mmctl {args.command}" if args.command else "mmctl"
        parser.exit(2, f"{prog}: error: unknown {what} {unknown[0]!r} "
                       f"(see {prog} --help)\n")
    if args.command is None:
        parser.exit(2, f"mmctl: error: give a COMMAND, one of {', '.join(COMMANDS)} "
                       f"(see mmctl --help)\n")
    try:
        return int(args.func(args) or 0)
    except MmctlError as exc:
        print(f"mmctl {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"mmctl {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
