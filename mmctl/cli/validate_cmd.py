"""``mmctl validate [ARM] [--params FILE.toml] [--model FILE.py:NAME]``: check a robot model.

Without ARM: Pinocchio against the closed-form model (eq. 64) for every Table-2 arm.
With ARM (a URDF path, an example-robot-data name or a Table-2 name): the rigid-body
identities of :mod:`mmctl.models.identities`; for a 2-link planar arm with
``--params`` (or a Table-2 name, with its own row) eq. 64 with that parameter table;
with ``--model`` the lab's own M(q) (and C(q, dq), G(q)) of any arm
(:mod:`mmctl.models.user_model`).
"""
from __future__ import annotations

import argparse
import json

from ..errors import ParameterError
from .._checks import DEFAULT_TOLERANCE, MAX_STATES
from . import command
from .model_cmd import load_with_warnings


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = command(
        subparsers, "validate", help="check a robot model: rigid-body identities, eq. 64",
        description="Without ARM: compare the mass matrix M, Coriolis matrix C, "
                    "accelerations ddq, M^-1 and gravity G from Pinocchio with the paper's "
                    "closed-form 2-link model (eq. 64) for every Table-2 arm, at random and "
                    "edge-case states.\n\n"
                    "With ARM (a URDF path, an example-robot-data name or a Table-2 name): "
                    "check the identities every rigid-body model obeys (M symmetric positive "
                    "definite, Mdot - 2C skew, C from the Christoffel symbols of M, forward "
                    "dynamics ABA = M^-1 (tau - C dq - G), energy balance) at random states; "
                    "with --params (a TOML file with J1 J2 m1 m2 r1 r2 ra1 ra2) a 2-link "
                    "planar arm against eq. 64 with that table; with --model FILE.py:NAME, "
                    "any arm against the lab's own closed form (M(q), optionally C(q, dq) "
                    "and G(q) in the arm's world gravity). Exit 1 if a check fails.",
        examples=["mmctl validate                          # all seven Table-2 arms",
                  "mmctl validate my.urdf --states 200",
                  "mmctl validate examples/three_link.urdf --model "
                  "examples/closed_form_3link.py:ThreeLinkPlanar"])
    p.add_argument("arm", nargs="?", metavar="ARM",
                   help="URDF path, example-robot-data name or Table-2 name")
    p.add_argument("--params", metavar="FILE.toml",
                   help="the arm's own Table-2 row (J1, J2, m1, m2, r1, r2, ra1, ra2) for the "
                        "eq.-64 check of a 2-link planar URDF")
    p.add_argument("--model", metavar="FILE.py:NAME",
                   help="the lab's own closed-form model of ARM: NAME in FILE.py is a class "
                        "(instantiated with no arguments) or an object with M(q) -> (nv, nv) "
                        "and optionally C(q, dq) -> (nv, nv), G(q) -> (nv,) and params; "
                        "compared with Pinocchio at random and edge-case states")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--states", default="1000", metavar="N",
                   help=f"random states (per arm), besides the edge cases (default 1000, "
                        f"at most {MAX_STATES})")
    p.add_argument("--seed", type=int, default=0, metavar="SEED",
                   help="random seed >= 0 (default 0)")
    p.add_argument("--tolerance", type=float, default=DEFAULT_TOLERANCE, metavar="TOL",
                   help=f"tolerance (default {DEFAULT_TOLERANCE:g}): absolute without ARM, "
                        f"relative for the exact identities and eq. 64 with ARM")
    p.set_defaults(func=run)
    return p

def _states(raw: str) -> int:
    """``--states`` as an integer (``1e4`` accepted), bounded before any work."""
    try:
        value = float(raw)
    except (TypeError, ValueError):
        raise ParameterError(f"--states {raw!r} is not a number") from None
    if value != value or value in (float("inf"), float("-inf")) or value != int(value):
        raise ParameterError(f"--states {raw!r} must be a whole number")
    n = int(value)
    if n > MAX_STATES:
        raise ParameterError(f"--states {raw} exceeds the limit {MAX_STATES}")
    return n


def run(args: argparse.Namespace) -> int:
    from ..models.identities import check_identities
    from ..models.table2 import TABLE2
    from ..models.user_model import load_user_model, probe_user_model, validate_user_model
    from ..models.validate import (check_planar_two_link, check_sizes, load_params_file,
                                   validate_closed_form, validate_table2)
    n = _states(args.states)
    if args.arm is None:
        if args.params:
            raise ParameterError("--params needs ARM (the URDF the table describes)")
        if args.model:
            raise ParameterError("--model needs ARM (the URDF the model describes)")
        check_sizes(n, args.seed, args.tolerance)
        report = validate_table2(n_random=n, seed=args.seed, tolerance=args.tolerance)
        if args.json:
            print(json.dumps(report.to_dict(), indent=2))
        else:
            print(report.format_table())
        return 0 if report.passed else 1

    check_sizes(n, args.seed, args.tolerance, minimum=1)
    params, params_source = None, ""
    if args.params is not None:
        params, params_source = load_params_file(args.params), args.params
    user = load_user_model(args.model) if args.model is not None else None
    arm = load_with_warnings(args.arm, None, "validate")
    if user is not None:
        probe_user_model(user, arm)          # shapes, before any state is evaluated
    if params is None and args.arm in TABLE2:
        params, params_source = TABLE2[args.arm], f"Table 2 row {args.arm}"
    if params is not None:
        check_planar_two_link(arm)
    identities = check_identities(arm, n_states=n, seed=args.seed, tolerance=args.tolerance)
    closed = None
    if params is not None:
        closed = validate_closed_form(arm, params, n_random=n, seed=args.seed,
                                      tolerance=args.tolerance, params_source=params_source)
    mine = None
    if user is not None:
        mine = validate_user_model(arm, user, n_random=n, seed=args.seed,
                                   tolerance=args.tolerance)
    passed = identities.passed and (closed is None or closed.passed) \
        and (mine is None or mine.passed)
    if args.json:
        out = identities.to_dict()
        out["passed"] = passed
        if closed is not None:
            out["closed_form"] = closed.to_dict()
        if mine is not None:
            out["user_model"] = mine.to_dict()
        print(json.dumps(out, indent=2))
    else:
        print(identities.format_table())
        for extra in (closed, mine):
            if extra is not None:
                print()
                print(extra.format_table())
        if closed is not None or mine is not None:
            print(f"\n{'PASS' if passed else 'FAIL'}")
    return 0 if passed else 1
