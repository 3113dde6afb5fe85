"""``mmctl model ROBOT``: joints, DOF, mass and neutral mass matrix of one arm."""
from __future__ import annotations

import argparse
import json
import math
import sys
import warnings

import numpy as np

from ..errors import ParameterError
from . import command

_AXES = {"RX": "revolute x", "RY": "revolute y", "RZ": "revolute z",
         "PX": "prismatic x", "PY": "prismatic y", "PZ": "prismatic z",
         "RevoluteUnaligned": "revolute", "PrismaticUnaligned": "prismatic"}


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = command(
        subparsers, "model", help="describe a robot model (Table-2 name, URDF path, example-robot-data)",
        description="Print the joints (type, position, effort and velocity limits), the "
                    "number of joints (DOF), the total mass and the mass matrix M at the "
                    "neutral configuration of ROBOT: a Table-2 name (R-1..R-7), a URDF path, "
                    "or an example-robot-data arm (ur5, panda, double_pendulum, ...).",
        examples=["mmctl model R-5",
                  "mmctl model my.urdf --json",
                  "mmctl model panda --all-joints          # keep the finger joints"])
    p.add_argument("robot", metavar="ROBOT", help="Table-2 name, URDF path or "
                                                  "example-robot-data name")
    p.add_argument("--json", action="store_true",
                   help='print {"name", "nq", "nv", "joint_names", "mass_matrix_neutral", '
                        '"total_mass", "locked_joints", "effort_limit", '
                        '"effort_limit_defaulted", "default_gravity", "source"}')
    locks = p.add_mutually_exclusive_group()
    locks.add_argument("--lock", action="append", default=None, metavar="JOINT[=VALUE]",
                       help="lock a joint (at 0 or VALUE) with Pinocchio's reduced model; "
                            "repeatable; replaces the default rule (joints named *gripper* "
                            "or *finger* are locked)")
    locks.add_argument("--all-joints", action="store_true",
                       help="lock nothing (keep the gripper/finger joints)")
    p.set_defaults(func=run)
    return p

def _locks(items: list[str] | None, all_joints: bool = False) -> dict[str, float] | None:
    """--lock items as a mapping; None (the default rule) when there are none."""
    if all_joints:
        return {}
    if not items:
        return None
    locks = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not name:
            raise ParameterError(f"--lock {item!r}: expected JOINT or JOINT=VALUE")
        try:
            locks[name] = float(value) if sep else 0.0
        except ValueError:
            raise ParameterError(f"--lock {item!r}: VALUE {value!r} is not a number") from None
    return locks


def _joint_type(model, jid: int) -> str:
    short = model.joints[jid].shortname().replace("JointModel", "")
    return _AXES.get(short, short)


def _fmt(x: float) -> str:
    return "inf" if x == math.inf else "-inf" if x == -math.inf else f"{x:.4g}"


def load_with_warnings(spec: str, locked_joints, command: str):
    """load_arm, printing each model warning as one line on stderr."""
    from ..models.robot import ModelWarning, load_arm
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ModelWarning)
        arm = load_arm(spec, locked_joints=locked_joints)
    for w in caught:
        if issubclass(w.category, ModelWarning):
            print(f"mmctl {command}: warning: {w.message}", file=sys.stderr)
        else:  # pragma: no cover - someone else's warning: pass it on
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return arm


def run(args: argparse.Namespace) -> int:
    arm = load_with_warnings(args.robot, _locks(args.lock, args.all_joints), "model")
    M = arm.mass_matrix()
    if args.json:
        print(json.dumps({
            "name": arm.name, "source": arm.source, "nq": arm.nq, "nv": arm.nv,
            "joint_names": arm.joint_names, "locked_joints": arm.locked_joint_names,
            "mass_matrix_neutral": M.tolist(), "total_mass": arm.total_mass,
            "effort_limit": arm.effort_limit.tolist(),
            "effort_limit_defaulted": arm.effort_limit_defaulted.tolist(),
            "default_gravity": arm.default_gravity.tolist()}, indent=2))
        return 0
    m = arm.model
    print(f"{arm.name}  (source: {arm.source})")
    print(f"nq = {arm.nq}, nv = {arm.nv}, total mass = {arm.total_mass:.6g} kg, "
          f"default gravity (world) = {arm.default_gravity.tolist()} m/s^2")
    if arm.locked_joint_names:
        print(f"locked: {', '.join(arm.locked_joint_names)}")
    width = max(len(n) for n in arm.joint_names)
    print(f"\n  #  {'joint':<{width}}  {'type':<12} {'lower':>9} {'upper':>9} "
          f"{'effort':>10} {'velocity':>9}")
    for k, name in enumerate(arm.joint_names, start=1):
        iq, iv = m.idx_qs[k], m.idx_vs[k]
        mark = "*" if arm.effort_limit_defaulted[iv] else " "
        print(f"{k:>3}  {name:<{width}}  {_joint_type(m, k):<12} "
              f"{_fmt(m.lowerPositionLimit[iq]):>9} {_fmt(m.upperPositionLimit[iq]):>9} "
              f"{_fmt(arm.effort_limit[iv]):>9}{mark} {_fmt(m.velocityLimit[iv]):>9}")
    if arm.effort_limit_defaulted.any():
        print("  * effort not given in the URDF: mmctl's default, 2 max|G_j| + "
              "10 rad/s^2 max M_jj (docs/notes/models.md)")
    print("\nM at the neutral configuration (q = 0):")
    with np.printoptions(precision=6, suppress=True, linewidth=120):
        print(M)
    return 0
