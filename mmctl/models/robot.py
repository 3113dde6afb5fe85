"""One fixed-base arm as a Pinocchio model: from a URDF, a Table-2 name, or example-robot-data.

Every URDF goes through the same pipeline before Pinocchio sees it, so that bad input
gives one clear :class:`mmctl.errors.ModelError` naming the file, element and field
(the checks live in :mod:`mmctl.models.urdf_checks`):

1. read it (missing / unreadable file), parse it with lxml (malformed XML, with line;
   libxml2's ``huge_tree`` option, so large valid files are read);
2. check its structure: a ``<robot>`` root, named and unique links and joints, joint
   parents/children that exist, one root link, a tree; joint types mmctl can model (a
   ``floating`` or ``planar`` joint means a floating base and is refused); the
   ``<limit>`` attributes URDF requires for revolute / prismatic joints; complete
   ``<inertial>`` elements with numeric values;
3. check its numbers: every number finite (anywhere in the file), the right count in
   ``xyz``/``rpy``/``size``/``rgba``..., revolute/prismatic ``lower <= upper``,
   ``effort``/``velocity`` >= 0; warn (:class:`ModelWarning`, one line) on a non-root
   link with no ``<inertial>`` that carries a child joint;
4. parse it with yourdfpy and check every link's inertial: mass > 0, inertia tensor
   symmetric positive definite and satisfying the triangle inequalities. Two ROS
   conventions are accepted: a massless frame link (mass 0 and a zero tensor) and a
   point mass (mass > 0 and a zero tensor);
5. build the Pinocchio model (``continuous`` joints become unbounded revolute joints,
   so every joint has one angle: ``nq == nv``), lock joints with
   ``pin.buildReducedModel`` (by default the gripper and finger joints, see
   :func:`default_locked_joints`), give frames that share a name (a link and a joint
   both called ``gripper``) unique names, and check there is at least one actuated
   joint and that the mass matrix at the neutral configuration is positive definite;
6. read each joint's effort limit; where the file gives none (no ``<limit effort>``, or
   ``effort="0"``) use the documented model-derived default
   (:meth:`ArmModel.default_effort_limit`), flagged in ``effort_limit_defaulted``.

One file is one model, whatever name it is loaded under: its world gravity comes from
its ``<mmctl gravity="gx gy gz"/>`` element when present (the Table-2 generator writes
``0 -9.81 0``), else REP-103's ``0 0 -9.81``; the lock rule and the effort default
depend only on the file's content.

Visual and collision geometry models are built lazily on first access (meshes are only
loaded when a viewer asks for them).
"""
from __future__ import annotations

import math
import os
import re
from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from .._checks import path_problem
from ..errors import ModelError
from .robot_data import (EXAMPLE_ROBOTS, example_robot_data_dir, example_robot_names,
                         known_robot_names)
from .table2 import TABLE2, ArmParams, get_params
from .urdf_checks import (MMCTL_ELEMENT, ModelWarning, captured_c_stderr, check_inertials,
                          check_numbers, check_structure, declared_efforts, mmctl_gravity,
                          parse_xml, parse_yourdfpy, pinocchio_xml, read_source,
                          warn_massless_links)

__all__ = ["ArmModel", "load_arm", "EXAMPLE_ROBOTS", "example_robot_data_dir",
           "example_robot_names", "known_robot_names", "STANDARD_GRAVITY",
           "TABLE2_GRAVITY", "URDF_GRAVITY", "ModelWarning", "DEFAULT_LOCK_PATTERN",
           "default_locked_joints", "DEFAULT_EFFORT_GRAVITY_FACTOR",
           "DEFAULT_EFFORT_ACCELERATION", "MMCTL_ELEMENT", "sampling_range"]

#: magnitude used by the physical gravity mode (Pinocchio's default), m/s^2
from .table2 import STANDARD_GRAVITY, TABLE2_GRAVITY, URDF_GRAVITY  # noqa: E402,F401


#: default lock rule: a movable joint whose name contains "gripper" or "finger" (any
#: case) is locked at 0, e.g. panda_finger_joint1/2, z1's jointGripper, so100's gripper
DEFAULT_LOCK_PATTERN = re.compile(r"gripper|finger", re.IGNORECASE)
#: default effort limit (no ``<limit effort>`` or ``effort="0"`` in the file):
#: FACTOR * max |G_j| + max M_jj * ACCELERATION over sampled configurations
DEFAULT_EFFORT_GRAVITY_FACTOR = 2.0
#: rad/s^2 (or m/s^2 for a prismatic joint); see :meth:`ArmModel.default_effort_limit`
DEFAULT_EFFORT_ACCELERATION = 10.0
_EFFORT_SAMPLES = 64


def sampling_range(model: pin.Model) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) (nq,) to draw random configurations from: the joint limits, or
    [-pi, pi] where a joint is unbounded or its range is empty (``lower >= upper``:
    URDF's default ``lower = upper = 0`` when a file gives no range)."""
    lo = np.array(model.lowerPositionLimit, dtype=float)
    hi = np.array(model.upperPositionLimit, dtype=float)
    free = ~np.isfinite(lo) | ~np.isfinite(hi) | (lo >= hi)
    lo[free], hi[free] = -math.pi, math.pi
    return lo, hi


def default_locked_joints(model: pin.Model) -> list[str]:
    """Movable joints the default rule locks: names matching :data:`DEFAULT_LOCK_PATTERN`.

    Nothing is locked when that would leave no actuated joint (a gripper on its own).
    """
    names = [n for n in list(model.names)[1:] if DEFAULT_LOCK_PATTERN.search(n)]
    return [] if len(names) >= model.njoints - 1 else names


def _unique_frame_names(model: pin.Model) -> None:
    """Rename frames that share a name so that every frame name is unique (in place).

    URDFs may give a link and a joint the same name (so100: link and joint
    ``gripper``; z1: link ``gripperStator`` and its fixed joint): Pinocchio then has a
    BODY frame and a JOINT / FIXED_JOINT frame of one name, and ``pin.appendModel``
    (used by :class:`~mmctl.models.formation.Formation`) refuses to look either up.
    The BODY frame (the link) keeps the name; every other frame of that name gets the
    suffix ``[<type>]``, e.g. ``gripper[joint]``, ``gripperStator[fixed_joint]``.
    """
    counts = Counter(f.name for f in model.frames)
    dup = {n for n, c in counts.items() if c > 1}
    if not dup:
        return
    taken = set(counts)
    for k in range(len(model.frames)):
        frame = model.frames[k]
        if frame.name in dup and frame.type != pin.FrameType.BODY:
            new = f"{frame.name}[{str(frame.type).rsplit('.', 1)[-1].lower()}]"
            while new in taken:
                new += "'"
            taken.add(new)
            frame.name = new
            model.frames[k] = frame


# ----------------------------------------------------------------------------------
# ArmModel
# ----------------------------------------------------------------------------------
class ArmModel:
    """A fixed-base arm: Pinocchio model plus where it came from.

    Attributes
    ----------
    name : str
    model : pin.Model
        the (possibly reduced) model; ``model.gravity`` is ``default_gravity``;
        ``model.effortLimit`` is ``effort_limit``; frame names are unique
    nq, nv : int
        equal: every joint is one angle or one displacement
    joint_names : list[str]
        actuated joints, in Pinocchio's (depth-first) order
    locked_joint_names : list[str]
        joints removed by ``pin.buildReducedModel``. By default (``locked_joints=None``)
        these are the movable joints whose name contains ``gripper`` or ``finger`` (any
        case): ``panda_finger_joint1/2``, z1's ``jointGripper``, so100/so101's
        ``gripper``; nothing is locked if that would lock every joint. Pass
        ``locked_joints=()`` to keep every joint, or a list / mapping to choose.
    effort_limit : ndarray (nv,)
        per-joint effort bound (N m or N) from the URDF's ``<limit effort>``; where the
        file gives none (no attribute, or ``effort="0"``), the default of
        :meth:`default_effort_limit`
    effort_limit_defaulted : ndarray (nv,) of bool
        True where ``effort_limit`` is that default
    urdf_path : Path | None
        the URDF file, or None when built from a string
    package_dirs : list[str]
        where ``package://`` mesh URIs are resolved
    default_gravity : ndarray (3,)
        the world gravity vector (m/s^2) this arm is meant for: the file's
        ``<mmctl gravity>`` element (the Table-2 files: -y, they move in the x-y plane,
        taken as vertical), else -z (REP-103, z up). A physical-mode Formation uses it
        as its world gravity; base rotations are mountings in that world.
    visual_model, collision_model : pin.GeometryModel
        built on first access
    """

    def __init__(self, *, name: str, model: pin.Model, full_model: pin.Model, urdf_xml: str,
                 urdf_path: Path | None, package_dirs: list[str],
                 default_gravity: Sequence[float], locked_ids: list[int],
                 q_ref: np.ndarray, source: str,
                 declared_effort: Mapping[str, float | None] | None = None):
        self.name = name
        self.model = model
        self.urdf_path = urdf_path
        self.package_dirs = list(package_dirs)
        self.default_gravity = np.array(default_gravity, dtype=float)
        self.default_gravity.setflags(write=False)
        self.source = source
        self._full_model = full_model
        self._urdf_xml = urdf_xml
        self._locked_ids = list(locked_ids)
        self._q_ref = q_ref
        self._geometry: tuple[pin.GeometryModel, pin.GeometryModel] | None = None
        self.locked_joint_names = [str(full_model.names[j]).removesuffix("[joint]")
                                   for j in self._locked_ids]
        self._check_mass_matrix()
        self._set_effort_limits(declared_effort)

    # ------------------------------------------------------------------ builders
    @classmethod
    def from_urdf(cls, path_or_xml: str | os.PathLike | bytes, name: str | None = None,
                  package_dirs: Sequence[str | os.PathLike] | None = None,
                  locked_joints: Sequence[str] | Mapping[str, float] | None = None, *,
                  default_gravity: Sequence[float] | None = None) -> "ArmModel":
        """Load a fixed-base arm from a URDF file path or an XML string.

        ``locked_joints``: joint names to lock at 0 (or a mapping name -> position),
        removed with ``pin.buildReducedModel``; None (the default) applies the
        gripper/finger rule (:func:`default_locked_joints`), ``()`` locks nothing.
        ``package_dirs`` default to the file's folder and its parent (and
        example-robot-data's share folder). ``default_gravity`` defaults to the file's
        ``<mmctl gravity>`` element, else ``URDF_GRAVITY`` (-z).
        """
        data, path, label = read_source(path_or_xml)
        root = parse_xml(data, label)
        check_structure(root, label)
        check_numbers(root, label)
        warn_massless_links(root, label)
        check_inertials(parse_yourdfpy(root, label), label)
        xml, converted = pinocchio_xml(root)
        declared = declared_efforts(root)
        with captured_c_stderr() as err:
            try:
                full = pin.buildModelFromXML(xml)
            except Exception as exc:
                full = exc
        if isinstance(full, Exception):
            detail = " ".join(line.strip() for line in err["text"].splitlines()
                              if line.strip() and not line.strip().startswith("at line"))
            detail = " ".join(str(detail or full).split())
            raise ModelError(f"{label}: Pinocchio cannot build a model: {detail}") from None
        if full.nv == 0:
            raise ModelError(f"{label}: no actuated joint (every joint is fixed)")
        if full.nq != full.nv:  # pragma: no cover - every accepted joint type is 1-DOF
            raise ModelError(f"{label}: a joint has more than one coordinate")
        # continuous joints: unbounded angle; no velocity given (absent or 0): unbounded
        for jname in converted:
            iq = full.idx_qs[full.getJointId(jname)]
            full.lowerPositionLimit[iq] = -np.inf
            full.upperPositionLimit[iq] = np.inf
        for jname, (_, velocity) in declared.items():
            if velocity is None and full.existJointName(jname):
                full.velocityLimit[full.idx_vs[full.getJointId(jname)]] = np.inf
        robot_name = name or root.get("name") or (path.stem if path else "robot")
        full.name = robot_name
        _unique_frame_names(full)
        model, locked_ids, q_ref = cls._reduce(full, locked_joints, label)
        _unique_frame_names(model)
        if default_gravity is None:
            file_g = mmctl_gravity(root, label)
            gravity = URDF_GRAVITY if file_g is None else file_g
        else:
            gravity = default_gravity
        try:
            g = np.asarray(gravity, dtype=float)
        except (TypeError, ValueError):
            g = np.zeros(0)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise ModelError(f"default_gravity must be 3 finite numbers, got {gravity!r}")
        model.gravity = pin.Motion(g, np.zeros(3))
        if package_dirs is None:
            dirs = [str(path.parent), str(path.parent.parent)] if path else []
            try:
                dirs.append(str(example_robot_data_dir()))
            except ModelError:
                pass
        else:
            dirs = [str(Path(d)) for d in package_dirs]
        arm = cls(name=robot_name, model=model, full_model=full, urdf_xml=xml, urdf_path=path,
                  package_dirs=dirs, default_gravity=g, locked_ids=locked_ids, q_ref=q_ref,
                  source=label, declared_effort={k: v[0] for k, v in declared.items()})
        return arm

    @classmethod
    def from_table2(cls, name: str | ArmParams,
                    locked_joints: Sequence[str] | Mapping[str, float] | None = None
                    ) -> "ArmModel":
        """A Table-2 arm (``"R-1"`` .. ``"R-7"``, or any :class:`ArmParams`).

        Uses the packaged ``mmctl/urdf/R-k.urdf`` when it matches the generator, else
        the generator's output in memory. Its gravity (``TABLE2_GRAVITY``) is written in
        the file (``<mmctl gravity="0 -9.81 0"/>``), so loading the file by path gives
        the same model.
        """
        from .urdf import package_urdf_dir, table2_urdf_string
        params = get_params(name) if isinstance(name, str) else name
        if not isinstance(params, ArmParams):
            raise ModelError(f"from_table2 expects a Table-2 name or ArmParams, got {name!r}")
        text = table2_urdf_string(params)
        source: str | Path = text
        if TABLE2.get(params.name) == params:
            packaged = package_urdf_dir() / f"{params.name}.urdf"
            try:
                if packaged.read_text(encoding="utf-8") == text:
                    source = packaged
            except OSError:
                pass
        return cls.from_urdf(source, name=params.name, locked_joints=locked_joints)

    @classmethod
    def from_example_robot_data(cls, name: str,
                                locked_joints: Sequence[str] | Mapping[str, float] | None = None
                                ) -> "ArmModel":
        """An example-robot-data arm by name (see :data:`EXAMPLE_ROBOTS`)."""
        if name not in EXAMPLE_ROBOTS:
            raise ModelError(f"unknown example-robot-data arm {name!r}; known: "
                             f"{', '.join(EXAMPLE_ROBOTS)}")
        share = example_robot_data_dir()
        path = share / "example-robot-data" / "robots" / EXAMPLE_ROBOTS[name]
        return cls.from_urdf(path, name=name, package_dirs=[str(share)],
                             locked_joints=locked_joints)

    @staticmethod
    def _reduce(full: pin.Model, locked_joints: Sequence[str] | Mapping[str, float] | None,
                label: str) -> tuple[pin.Model, list[int], np.ndarray]:
        if locked_joints is None:
            locked_joints = default_locked_joints(full)
        if isinstance(locked_joints, str):
            locked_joints = [locked_joints]
        values = dict(locked_joints) if isinstance(locked_joints, Mapping) \
            else {j: 0.0 for j in locked_joints}
        q_ref = pin.neutral(full)
        if not values:
            return full, [], q_ref
        names = list(full.names)[1:]
        ids = []
        for jname, value in values.items():
            if jname not in names:
                raise ModelError(f"{label}: cannot lock joint {jname!r}: no such movable "
                                 f"joint (joints: {', '.join(names)})")
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ModelError(f"{label}: locked joint {jname!r} position {value!r} is not "
                                 f"a number") from None
            if not math.isfinite(value):
                raise ModelError(f"{label}: locked joint {jname!r} position {value!r} is not "
                                 f"finite")
            jid = full.getJointId(jname)
            q_ref[full.idx_qs[jid]] = value
            ids.append(jid)
        if len(ids) == full.njoints - 1:
            raise ModelError(f"{label}: no actuated joint left after locking "
                             f"{', '.join(values)}")
        # a locked joint becomes a FIXED_JOINT frame of the joint's name: rename it when a
        # link has that name (so100's joint and link "gripper") so frames stay unique
        bodies = {f.name for f in full.frames if f.type == pin.FrameType.BODY}
        for jid in ids:
            if full.names[jid] in bodies:
                full.names[jid] = full.names[jid] + "[joint]"
        model = pin.buildReducedModel(full, sorted(ids), q_ref)
        model.name = full.name
        return model, sorted(ids), q_ref

    # ------------------------------------------------------------------ effort limits
    def default_effort_limit(self, samples: int = _EFFORT_SAMPLES, seed: int = 0) -> np.ndarray:
        """The documented effort bound (nv,) for joints whose URDF gives none.

        ``DEFAULT_EFFORT_GRAVITY_FACTOR * max|G_j(q)| + DEFAULT_EFFORT_ACCELERATION *
        max M_jj(q)``, the maxima over the neutral configuration and ``samples`` seeded
        uniform configurations (within the joint limits, see :func:`sampling_range`),
        with the arm's own gravity: twice the worst static load plus the torque that
        accelerates the joint at 10 rad/s^2 with the rest of the arm rigid. It depends
        only on the file's content (deterministic).
        """
        model = self.model
        data = model.createData()
        lo, hi = sampling_range(model)
        rng = np.random.default_rng(seed)
        qs = np.vstack([pin.neutral(model), rng.uniform(lo, hi, (samples, model.nq))])
        gmax = np.zeros(model.nv)
        mmax = np.zeros(model.nv)
        for q in qs:
            gmax = np.maximum(gmax, np.abs(pin.computeGeneralizedGravity(model, data, q)))
            mmax = np.maximum(mmax, np.diag(pin.crba(model, data, q)))
        return DEFAULT_EFFORT_GRAVITY_FACTOR * gmax + DEFAULT_EFFORT_ACCELERATION * mmax

    def _set_effort_limits(self, declared: Mapping[str, float | None] | None) -> None:
        names = self.joint_names
        if declared is None:  # built by hand: trust the model where it is positive, finite
            given = [float(e) if np.isfinite(e) and e > 0 else None
                     for e in self.model.effortLimit]
        else:
            given = [declared.get(n) for n in names]
        defaulted = np.array([g is None for g in given], dtype=bool)
        limit = np.array([np.nan if g is None else g for g in given], dtype=float)
        if defaulted.any():
            limit[defaulted] = self.default_effort_limit()[defaulted]
            if not np.all(np.isfinite(limit)):
                bad = [n for n, v in zip(names, limit) if not np.isfinite(v)]
                raise ModelError(f"{self.source}: the default effort limit of joint "
                                 f"{bad[0]!r} is not finite (an inertial value overflows)")
        self.model.effortLimit = limit.copy()
        limit.setflags(write=False)
        defaulted.setflags(write=False)
        self.effort_limit = limit
        self.effort_limit_defaulted = defaulted

    def _check_mass_matrix(self) -> None:
        """M at the neutral configuration positive definite (every joint moves inertia)."""
        M = self.mass_matrix()
        if not np.all(np.isfinite(M)):
            raise ModelError(f"{self.source}: the mass matrix at the neutral configuration is "
                             f"not finite (an inertial value overflows: max |M| > 1e308)")
        try:
            np.linalg.cholesky(M)
        except np.linalg.LinAlgError:
            diag = np.diag(M)
            bad = [n for n, d in zip(self.joint_names, diag) if not d > 0]
            raise ModelError(
                f"{self.source}: the mass matrix at the neutral configuration is not positive "
                f"definite" + (f" (joints moving no inertia: {', '.join(bad)})" if bad else "")
            ) from None

    # ------------------------------------------------------------------ queries
    @property
    def nq(self) -> int:
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        return int(self.model.nv)

    @property
    def joint_names(self) -> list[str]:
        return list(self.model.names)[1:]

    @property
    def total_mass(self) -> float:
        """Mass of every link (kg), the fixed base and locked links included."""
        return float(sum(inertia.mass for inertia in self.model.inertias))

    def neutral(self) -> np.ndarray:
        """The neutral configuration (zeros for these joints)."""
        return pin.neutral(self.model)

    def create_data(self) -> pin.Data:
        return self.model.createData()

    def mass_matrix(self, q: Sequence[float] | None = None) -> np.ndarray:
        """M(q) (nv, nv), symmetric, by CRBA (neutral configuration by default)."""
        q = self.neutral() if q is None else np.asarray(q, dtype=float)
        if q.shape != (self.nq,):
            raise ModelError(f"{self.name}: q must have shape ({self.nq},), got {q.shape}")
        M = pin.crba(self.model, self.model.createData(), q).copy()
        return np.triu(M) + np.triu(M, 1).T

    # ------------------------------------------------------------------ geometry
    def _build_geometry(self) -> tuple[pin.GeometryModel, pin.GeometryModel]:
        if self._geometry is None:
            geoms = []
            for kind in (pin.GeometryType.VISUAL, pin.GeometryType.COLLISION):
                with captured_c_stderr() as err:
                    try:
                        g = pin.buildGeomFromUrdfString(self._full_model, self._urdf_xml, kind,
                                                        package_dirs=self.package_dirs)
                    except Exception as exc:
                        g = exc
                if isinstance(g, Exception):
                    raise ModelError(f"{self.source}: cannot load {kind.name.lower()} geometry: "
                                     f"{g} {err['text'].strip()}".strip()) from None
                geoms.append(g)
            if self._locked_ids:
                _, geoms = pin.buildReducedModel(self._full_model, geoms, self._locked_ids,
                                                 self._q_ref)
            self._geometry = (geoms[0], geoms[1])
        return self._geometry

    @property
    def visual_model(self) -> pin.GeometryModel:
        return self._build_geometry()[0]

    @property
    def collision_model(self) -> pin.GeometryModel:
        return self._build_geometry()[1]

    def __repr__(self) -> str:
        return (f"ArmModel(name={self.name!r}, nv={self.nv}, joints={self.joint_names}, "
                f"source={self.source!r})")


def load_arm(spec: str | os.PathLike, *,
             locked_joints: Sequence[str] | Mapping[str, float] | None = None) -> ArmModel:
    """An arm from a Table-2 name, a URDF path (or XML string), or an example-robot-data name.

    Names are tried first; anything that looks like a path (ends in ``.urdf`` / ``.xml``
    or contains a path separator) or names an existing file is loaded as a URDF.
    ``locked_joints=None`` applies the default gripper/finger rule
    (:func:`default_locked_joints`); ``()`` keeps every joint.
    """
    if isinstance(spec, str) and not spec.strip():
        raise ModelError(f"robot {spec!r} is empty: give a Table-2 name (R-1..R-7), an "
                         f"example-robot-data name (ur5, panda, ...) or a URDF file path")
    if isinstance(spec, str) and spec in TABLE2:
        return ArmModel.from_table2(spec, locked_joints=locked_joints)
    if isinstance(spec, str) and spec in EXAMPLE_ROBOTS:
        return ArmModel.from_example_robot_data(spec, locked_joints=locked_joints)
    if isinstance(spec, (bytes, os.PathLike)):
        return ArmModel.from_urdf(spec, locked_joints=locked_joints)
    if isinstance(spec, str):
        s = spec.strip()
        looks_like_path = (s.startswith("<") or s.lower().endswith((".urdf", ".xml"))
                           or os.sep in s or "/" in s or path_problem(s) is not None
                           or Path(s).expanduser().exists())
        if looks_like_path:
            return ArmModel.from_urdf(spec, locked_joints=locked_joints)
    raise ModelError(
        f"unknown robot {spec!r}: not a Table-2 arm, an example-robot-data arm or a URDF "
        f"file; known names: {', '.join(known_robot_names())}")
