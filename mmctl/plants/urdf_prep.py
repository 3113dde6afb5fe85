"""One arm's URDF rewritten for an outside simulator (MuJoCo, Drake).

Both simulators read the URDF mmctl's :class:`~mmctl.models.ArmModel` was built from
(the text Pinocchio parsed, after mmctl's checks). Before they see it:

* ``<visual>``, ``<collision>``, ``<transmission>``, ``<gazebo>``, ``<mmctl>``,
  ``<safety_controller>`` and ``<calibration>`` are
  removed: contacts are off, so no geometry is needed; this also removes every
  ``package://`` mesh URI (which neither resolves the way ROS does) and kinova's
  ``.dae`` collision mesh (which MuJoCo cannot read). Torque goes through the applied
  generalized force, so no transmission / actuator is needed;
* each joint mmctl locked (``ArmModel.locked_joint_names``: panda's fingers, z1's
  gripper) becomes ``fixed`` at its lock position (its origin composed with the joint
  motion at that position), so the simulator has exactly mmctl's N joints;
* revolute joints become ``continuous`` (no range): mmctl's model has no joint limit,
  so none may act in the simulator either (a prismatic joint keeps its range and the
  adapter switches limits off);
* a root link named ``world`` is renamed ``world_link``: Drake (and URDF convention)
  would weld it to the world at the identity, where mmctl puts the base at its pose;
* ``dynamics="rigid"`` removes every ``<dynamics>`` element (damping, friction), so
  the simulator integrates mmctl's rigid-body model; ``"urdf"`` keeps them;
* ``mass_error`` > 0 (``[plant] mass_error`` on an outside plant, R-9): every
  ``<link>`` with an ``<inertial>`` gets its mass, its centre-of-mass lever (the
  ``<origin xyz>`` in the link frame) and its rotational inertia (the six ``ixx`` …
  ``izz``, about the centre of mass, in the ``<origin rpy>`` frame: a positive scale
  is frame-free) each scaled by a factor ``1 + U(−mass_error, mass_error)``, three
  draws per link in document order from the caller's generator: the law of
  :func:`mmctl.sim.plant.perturbed_model`, applied per URDF link rather than per
  Pinocchio body (Pinocchio merges links joined by fixed joints into one body, and
  orders bodies by joint, not by document), so the draws, and the plant, differ
  from mmctl's own perturbed plant at the same seed.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
from lxml import etree

from ..models import ArmModel

__all__ = ["simulator_urdf", "root_link", "perturb_inertials", "DYNAMICS"]

DYNAMICS = ("rigid", "urdf")
_DROP = ("visual", "collision", "transmission", "gazebo", "mmctl", "safety_controller",
         "calibration")


def _vec(el, attr: str, default: str) -> np.ndarray:
    return np.array([float(v) for v in (el.get(attr) or default).split()], dtype=float)


def _origin(joint) -> pin.SE3:
    o = joint.find("origin")
    if o is None:
        return pin.SE3.Identity()
    return pin.SE3(pin.rpy.rpyToMatrix(*_vec(o, "rpy", "0 0 0")), _vec(o, "xyz", "0 0 0"))


def _lock(joint, value: float) -> None:
    """Make ``joint`` fixed at position ``value`` (origin · motion(value))."""
    kind = joint.get("type")
    if value != 0.0 and kind in ("revolute", "continuous", "prismatic"):
        ax = joint.find("axis")
        axis = _vec(ax, "xyz", "1 0 0") if ax is not None else np.array([1.0, 0.0, 0.0])
        axis = axis / np.linalg.norm(axis)
        motion = (pin.SE3(pin.exp3(axis * value), np.zeros(3)) if kind != "prismatic"
                  else pin.SE3(np.eye(3), axis * value))
        X = _origin(joint) * motion
        o = joint.find("origin")
        if o is None:
            o = etree.SubElement(joint, "origin")
        o.set("xyz", " ".join(repr(float(v)) for v in X.translation))
        o.set("rpy", " ".join(repr(float(v)) for v in pin.rpy.matrixToRpy(X.rotation)))
    joint.set("type", "fixed")
    for child in ("axis", "limit", "dynamics", "mimic", "calibration", "safety_controller"):
        for el in joint.findall(child):
            joint.remove(el)


def _locked_values(arm: ArmModel) -> dict[str, float]:
    full = arm._full_model            # the model before locking, and the lock positions
    q_ref = arm._q_ref
    out = {}
    for name in arm.locked_joint_names:
        jid = full.getJointId(name) if full.existJointName(name) \
            else full.getJointId(name + "[joint]")
        out[name] = float(q_ref[full.idx_qs[jid]])
    return out


_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def perturb_inertials(root, rng: np.random.Generator, err: float) -> int:
    """Scale, in place, every link's mass, centre-of-mass lever and rotational inertia
    by independent factors 1 + U(−err, err) (module docstring); the number of links
    perturbed. ``root``: the parsed ``<robot>`` element."""
    count = 0
    for link in root.findall("link"):
        inert = link.find("inertial")
        if inert is None:
            continue
        fm, fc, fi = (float(x) for x in 1.0 + rng.uniform(-err, err, size=3))
        m = inert.find("mass")
        if m is not None:
            m.set("value", repr(float(float(m.get("value", "0")) * fm)))
        o = inert.find("origin")
        if o is not None and o.get("xyz"):
            o.set("xyz", " ".join(repr(float(v * fc)) for v in _vec(o, "xyz", "0 0 0")))
        i = inert.find("inertia")
        if i is not None:
            for k in _INERTIA_KEYS:
                if i.get(k) is not None:
                    i.set(k, repr(float(float(i.get(k)) * fi)))
        count += 1
    return count


def simulator_urdf(arm: ArmModel, dynamics: str = "rigid", *, mass_error: float = 0.0,
                   rng: np.random.Generator | None = None) -> str:
    """The URDF text of ``arm`` for MuJoCo / Drake (module docstring); ``mass_error``
    > 0 perturbs its inertials with draws from ``rng``."""
    root = etree.fromstring(arm._urdf_xml.encode("utf-8"))   # what Pinocchio parsed
    if mass_error > 0.0:
        perturb_inertials(root, rng if rng is not None else np.random.default_rng(0),
                          float(mass_error))
    for tag in _DROP:
        for el in list(root.iter(tag)):
            el.getparent().remove(el)
    locked = _locked_values(arm)
    children = set()
    for joint in root.findall("joint"):
        name = joint.get("name")
        ch = joint.find("child")
        if ch is not None:
            children.add(ch.get("link"))
        if name in locked:
            _lock(joint, locked[name])
            continue
        if joint.get("type") == "revolute":       # mmctl's model has no joint limit
            joint.set("type", "continuous")
            for el in joint.findall("limit"):
                joint.remove(el)
        if dynamics == "rigid":
            for el in joint.findall("dynamics"):
                joint.remove(el)
    roots = [lk for lk in root.findall("link") if lk.get("name") not in children]
    if len(roots) == 1 and roots[0].get("name") == "world":
        roots[0].set("name", "world_link")
        for joint in root.findall("joint"):
            p = joint.find("parent")
            if p is not None and p.get("link") == "world":
                p.set("link", "world_link")
    return etree.tostring(root, encoding="unicode")


def root_link(urdf: str) -> str:
    """Name of the URDF's root link (the one that is no joint's child)."""
    root = etree.fromstring(urdf.encode("utf-8"))
    children = {j.find("child").get("link") for j in root.findall("joint")}
    return next(lk.get("name") for lk in root.findall("link")
                if lk.get("name") not in children)
