"""The ``mmctl`` command line.

Each sub-command lives in its own module ``mmctl.cli.<name>_cmd`` exposing
``add_parser(subparsers)`` (which registers the sub-parser with :func:`command`: a
description in plain words, the paper's symbols in parentheses, and 2-3 examples at
the end of ``--help``; and sets ``func``) and the function it points to,
``run(args) -> int``. Metavars are the same everywhere: SCENARIO, DIR (a folder), S
(seconds), N (a count), ARMS (comma-separated arm names), SEED. Errors that mmctl raises on purpose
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
import re
import sys
import textwrap

from ..errors import MmctlError

#: sub-command modules, in the order ``mmctl --help`` lists them
COMMANDS = ("scenarios", "urdf", "validate", "model", "run", "bench", "compare", "sweep",
            "view", "robustness", "margins")

#: width the descriptions are wrapped to (argparse does not rewrap them)
WIDTH = 78


def version() -> str:
    """mmctl's version, from the installed package's metadata (else the module's)."""
    from importlib import metadata
    try:
        return metadata.version("mmctl")
    except metadata.PackageNotFoundError:          # pragma: no cover - not installed
        from .. import __version__
        return __version__


def scenario_help(default: str | None = "paper") -> str:
    """The help of a SCENARIO argument: the shipped names, and the file form."""
    from ..sim.scenario_merge import BUILTIN
    tail = f" (default {default})" if default else ""
    return (f"a shipped scenario ({', '.join(BUILTIN)}; see mmctl scenarios) or a .toml "
            f"file{tail}")


def command(sub, name: str, *, help: str, description: str, examples: list[str]):
    """Register sub-command ``name``: ``description`` wrapped here (paragraphs split on
    blank lines), ``examples`` listed at the end of its ``--help`` unwrapped."""
    paras = [textwrap.fill(" ".join(par.split()), WIDTH) for par in description.split("\n\n")]
    width = max(len(e.split("#")[0].rstrip()) for e in examples) + 2
    lines = []
    for e in examples:
        cmd, _, note = e.partition("#")
        lines.append(f"  {cmd.rstrip():<{width}}# {note.strip()}" if note else f"  {cmd}")
    return sub.add_parser(name, help=help, description="\n\n".join(paras),
                          epilog="examples:\n" + "\n".join(lines),
                          formatter_class=_Formatter)


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Option help wrapped at spaces only: a scenario name (``any-arm-networked``) or a
    key is never split at its hyphens."""

    def _split_lines(self, text, width):
        return textwrap.wrap(" ".join(text.split()), width, break_on_hyphens=False)


def add_set_option(p) -> None:
    """``--set SECTION.KEY=VALUE`` (repeatable): change one scenario key."""
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   dest="sets",
                   help="change one scenario key, e.g. --set qppc.Ta=10 or --set "
                        "formation.arms='[\"my.urdf\"]*4' (VALUE is TOML; LIST*n repeats a "
                        "list; repeatable)")


def finite_number(text: str) -> float:
    """argparse type: a finite float, with the message the CLI prints on a bad value."""
    try:
        x = float(text)
    except ValueError:
        x = math.nan
    if not math.isfinite(x):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return x


def plant_spec(text: str) -> dict:
    """argparse type of ``--plant ENGINE[:DYNAMICS]`` (``mujoco``, ``drake:urdf``...): the
    ``[plant]`` keys it sets."""
    engine, _, dynamics = text.partition(":")
    if engine not in ("pinocchio", "mujoco", "drake"):
        raise argparse.ArgumentTypeError(f"expected pinocchio, mujoco or drake (optionally "
                                         f":rigid or :urdf), got {text!r}")
    if dynamics not in ("", "rigid", "urdf"):
        raise argparse.ArgumentTypeError(f"the dynamics after ':' must be rigid or urdf, "
                                         f"got {text!r}")
    if engine == "pinocchio" and dynamics == "urdf":
        raise argparse.ArgumentTypeError("pinocchio:urdf: mmctl's own plant has no URDF "
                                         "damping or friction (use mujoco:urdf or drake:urdf)")
    return {"engine": engine, "dynamics": dynamics or "rigid"}


def require_plant(spec: dict) -> None:
    """Refuse, in one line naming the extra, an outside simulator that is not installed
    (before any work)."""
    if spec["engine"] != "pinocchio":
        from ..plants.base import require
        require({"mujoco": "mujoco", "drake": "pydrake"}[spec["engine"]], spec["engine"])


PLANT_HELP = ("integrate the plant with ENGINE: pinocchio (mmctl's own, the default), mujoco "
              "or drake; :urdf keeps the URDF's joint damping and friction, which the "
              "controller does not know (default :rigid)")


#: a value that argparse would take for an option because it starts with '-'
_NEGATIVE = re.compile(r"^-(\d|\.\d|inf\b|infinity\b|nan\b)", re.IGNORECASE)


def _join_negative_values(parser: argparse.ArgumentParser, argv: list[str]) -> list[str]:
    """``--opt -1e-9`` -> ``--opt=-1e-9`` for the options of the chosen command that take
    a value: argparse reads a token starting with '-' as an option (and then says
    "expected one argument") unless it is a plain negative integer or decimal."""
    sub = next((a for a in parser._actions if isinstance(a, argparse._SubParsersAction)), None)
    cmd = next((a for a in argv if not a.startswith("-")), None)
    if sub is None or cmd not in sub.choices:
        return list(argv)
    takes_value = {o for a in sub.choices[cmd]._actions if a.option_strings and a.nargs is None
                   for o in a.option_strings}
    out, i = [], 0
    while i < len(argv):
        tok = argv[i]
        if tok == "--":
            out += argv[i:]
            break
        if tok in takes_value and i + 1 < len(argv) and _NEGATIVE.match(argv[i + 1]):
            out.append(f"{tok}={argv[i + 1]}")
            i += 2
            continue
        out.append(tok)
        i += 1
    return out


class _Parser(argparse.ArgumentParser):
    """argparse with one-line usage errors (the usage itself is in ``--help``)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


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
    parser = _Parser(
        prog="mmctl",
        description="Fault-tolerant cooperative control of several robot arms, after Zhang "
                    "et al., Sensors 2025 (run mmctl COMMAND --help for one command).",
        epilog="examples:\n  mmctl scenarios               # the shipped scenarios\n"
               "  mmctl run any-arm --set formation.arms='[\"my.urdf\"]*4'\n"
               "  mmctl run --help",
        formatter_class=_Formatter)
    parser.add_argument("--version", action="version", version=f"mmctl {version()}")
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
    args, extra = parser.parse_known_args(_join_negative_values(parser, args_in))
    extra = [a for a in extra if a != "--"]        # a trailing "--" ends nothing: fine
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
