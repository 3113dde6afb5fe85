"""Checks on a URDF before Pinocchio sees it: one clear :class:`ModelError` per bad input.

Used by :meth:`mmctl.models.robot.ArmModel.from_urdf`. Every message is one line that
names the file (or ``<URDF string>``), the element (``link 'l1' <inertial><origin>``,
``joint 'j1' <limit>``), the attribute and the value as written.

* :func:`read_source` / :func:`parse_xml`: missing or unreadable file, malformed XML
  (with its line). lxml parses with libxml2's ``huge_tree`` option, so large but valid
  files (a text node or attribute over 10 MB, deep nesting) are read.
* :func:`check_structure`: a ``<robot>`` root, named and unique links and joints,
  parents/children that exist, one root link, a tree; joint types mmctl can model; the
  ``<limit>`` URDF requires for revolute/prismatic joints; complete ``<inertial>``
  elements.
* :func:`check_numbers`: every numeric attribute URDF defines (``xyz``, ``rpy``,
  ``value``, ``ixx`` .., ``lower``, ``upper``, ``effort``, ``velocity``, ``size``,
  ``rgba``, ...) holds the right count of finite numbers, and *no attribute anywhere*
  holds a non-finite number (``nan``, ``inf``, ``1e400``): urdfdom silently drops an
  inertial whose origin is ``nan``. Revolute/prismatic ``lower > upper`` is refused;
  ``effort`` and ``velocity`` must be >= 0.
* :func:`warn_massless_links`: a :class:`ModelWarning` (one line) for a link with no
  ``<inertial>`` that carries a child joint (it is not the root): it becomes massless,
  which is legal but usually a mistake.
* :func:`check_inertials`: mass > 0, inertia symmetric positive definite and meeting
  the triangle inequalities (a massless frame link and a point mass are accepted).
* :func:`mmctl_gravity`: the optional ``<mmctl gravity="gx gy gz"/>`` element, the world
  gravity the file's arm is meant for (the Table-2 generator writes it), so one file
  describes one model however it is loaded.
"""
from __future__ import annotations

import contextlib
import copy
import math
import os
import tempfile
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import yourdfpy
from lxml import etree

from .._checks import path_problem, shown
from ..errors import ModelError

__all__ = ["ModelWarning", "MMCTL_ELEMENT", "JOINT_TYPES", "captured_c_stderr", "read_source",
           "parse_xml", "check_structure", "check_numbers", "warn_massless_links",
           "parse_yourdfpy", "check_inertials", "pinocchio_xml", "declared_efforts",
           "mmctl_gravity"]

JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed")
_FLOATING_TYPES = ("floating", "planar")
_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
#: the mmctl-specific element of a URDF (ignored by urdfdom and yourdfpy)
MMCTL_ELEMENT = "mmctl"

#: (element tag, attribute) -> how many numbers it holds (URDF specification)
_NUMERIC: dict[tuple[str, str], int] = {
    **{("origin", a): 3 for a in ("xyz", "rpy")},
    ("axis", "xyz"): 3,
    ("mass", "value"): 1,
    **{("inertia", k): 1 for k in _INERTIA_KEYS},
    **{("limit", a): 1 for a in ("lower", "upper", "effort", "velocity")},
    **{("safety_controller", a): 1 for a in ("soft_lower_limit", "soft_upper_limit",
                                             "k_position", "k_velocity")},
    **{("dynamics", a): 1 for a in ("damping", "friction")},
    **{("mimic", a): 1 for a in ("multiplier", "offset")},
    **{("calibration", a): 1 for a in ("rising", "falling")},
    ("box", "size"): 3,
    ("cylinder", "radius"): 1, ("cylinder", "length"): 1,
    ("capsule", "radius"): 1, ("capsule", "length"): 1,
    ("sphere", "radius"): 1,
    ("mesh", "scale"): 3,
    ("color", "rgba"): 4,
    (MMCTL_ELEMENT, "gravity"): 3,
}
#: attributes that hold names or paths, never numbers
_TEXT_ATTRS = frozenset({"name", "link", "joint", "filename", "type", "version", "reference"})


class ModelWarning(UserWarning):
    """A URDF is accepted but probably not what its author meant (one line)."""


# ----------------------------------------------------------------------------------
# reading
# ----------------------------------------------------------------------------------
@contextlib.contextmanager
def captured_c_stderr():
    """Redirect file descriptor 2 (urdfdom prints there) and collect what was written."""
    box = {"text": ""}
    try:
        fd = os.dup(2)
    except OSError:  # pragma: no cover - no stderr at all
        yield box
        return
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        try:
            os.dup2(tmp.fileno(), 2)
            yield box
        finally:
            os.dup2(fd, 2)
            os.close(fd)
            tmp.seek(0)
            box["text"] = tmp.read().decode("utf-8", "replace")


def read_source(path_or_xml: Any) -> tuple[bytes, Path | None, str]:
    """(bytes, path or None, label for messages) of a URDF path or XML text."""
    if isinstance(path_or_xml, bytes):
        return path_or_xml, None, "<URDF string>"
    if isinstance(path_or_xml, str) and path_or_xml.lstrip().startswith("<"):
        try:
            return path_or_xml.encode("utf-8"), None, "<URDF string>"
        except UnicodeEncodeError as exc:
            raise ModelError(f"<URDF string>: character {exc.start + 1} cannot be encoded "
                             f"as UTF-8 ({exc.reason})") from None
    if not isinstance(path_or_xml, (str, os.PathLike)):
        raise ModelError(f"expected a URDF path or XML string, got {type(path_or_xml).__name__}")
    if not str(os.fspath(path_or_xml)).strip():
        raise ModelError("the URDF path is empty: give a Table-2 name (R-1..R-7), an "
                         "example-robot-data name (ur5, panda, ...) or a .urdf file")
    raw = os.fspath(path_or_xml)
    problem = path_problem(str(raw))
    if problem:
        raise ModelError(f"URDF path {shown(str(raw))}: {problem}")
    path = Path(path_or_xml).expanduser()
    label = str(path)
    if str(raw).endswith(("/", os.sep)) and path.is_file():
        raise ModelError(f"URDF path {raw}: ends with '/' but {label} is a file, not a "
                         f"folder (drop the trailing '/')")
    if not path.exists():
        raise ModelError(f"URDF file not found: {label}")
    if not path.is_file():
        raise ModelError(f"URDF path is not a file: {label}")
    try:
        return path.read_bytes(), path.resolve(), label
    except OSError as exc:
        raise ModelError(f"cannot read URDF file {label}: {exc.strerror or exc}") from None


def parse_xml(data: bytes, label: str) -> etree._Element:
    """The ``<robot>`` element (lxml, comments dropped, ``huge_tree`` for large files)."""
    parser = etree.XMLParser(remove_comments=True, resolve_entities=False, no_network=True,
                             huge_tree=True)
    try:
        root = etree.fromstring(data, parser)
    except etree.XMLSyntaxError as exc:
        line = f" at line {exc.lineno}" if getattr(exc, "lineno", None) else ""
        msg = " ".join(str(getattr(exc, "msg", None) or exc).split())
        raise ModelError(f"{label}: malformed XML{line}: {msg}") from None
    if root is None or not isinstance(root.tag, str) or root.tag != "robot":
        tag = getattr(root, "tag", None)
        raise ModelError(f"{label}: root element is <{tag}>, expected <robot>")
    return root


# ----------------------------------------------------------------------------------
# structure and numbers
# ----------------------------------------------------------------------------------
def _float_attr(el: etree._Element, attr: str, where: str, label: str) -> float:
    raw = el.get(attr)
    if raw is None:
        raise ModelError(f"{label}: {where} <{el.tag}> has no '{attr}' attribute")
    try:
        return float(raw)
    except ValueError:
        raise ModelError(f"{label}: {where} <{el.tag} {attr}={raw!r}> is not a number") from None


def _owner(el: etree._Element) -> str:
    """``link 'l1' <inertial><origin>``: the enclosing link/joint/material and the path."""
    tags = []
    cur = el
    while cur is not None and cur.getparent() is not None:
        parent = cur.getparent()
        if parent.tag == "robot":
            head = f"{cur.tag} {cur.get('name')!r}" if cur.get("name") is not None \
                else f"<{cur.tag}>"
            return head + (" " + "".join(f"<{t}>" for t in reversed(tags)) if tags else "")
        tags.append(cur.tag)
        cur = parent
    return f"<{el.tag}>"


def check_structure(root: etree._Element, label: str) -> None:
    """Structural checks on the raw XML (what yourdfpy silently defaults or drops)."""
    links: dict[str, etree._Element] = {}
    for k, link in enumerate(root.findall("link")):
        name = link.get("name")
        if not name:
            raise ModelError(f"{label}: <link> #{k + 1} has no 'name' attribute")
        if name in links:
            raise ModelError(f"{label}: duplicate <link name={name!r}>")
        links[name] = link
        inertial = link.find("inertial")
        if inertial is not None:
            where = f"link {name!r} <inertial>"
            mass = inertial.find("mass")
            if mass is None:
                raise ModelError(f"{label}: {where} has no <mass> element")
            _float_attr(mass, "value", where, label)
            inertia = inertial.find("inertia")
            if inertia is None:
                raise ModelError(f"{label}: {where} has no <inertia> element")
            for key in _INERTIA_KEYS:
                _float_attr(inertia, key, where, label)
    if not links:
        raise ModelError(f"{label}: <robot> has no <link>")
    joints: set[str] = set()
    children: dict[str, str] = {}
    for k, joint in enumerate(root.findall("joint")):
        name = joint.get("name")
        if not name:
            raise ModelError(f"{label}: <joint> #{k + 1} has no 'name' attribute")
        if name in joints:
            raise ModelError(f"{label}: duplicate <joint name={name!r}>")
        joints.add(name)
        jtype = joint.get("type")
        if jtype in _FLOATING_TYPES:
            raise ModelError(
                f"{label}: joint {name!r} has type={jtype!r}: a floating base; mmctl models "
                f"fixed-base arms only (types {', '.join(JOINT_TYPES)})")
        if jtype not in JOINT_TYPES:
            raise ModelError(f"{label}: joint {name!r} has unsupported type={jtype!r} "
                             f"(supported: {', '.join(JOINT_TYPES)})")
        ends = {}
        for end in ("parent", "child"):
            el = joint.find(end)
            if el is None or not el.get("link"):
                raise ModelError(f"{label}: joint {name!r} has no <{end} link=...>")
            if el.get("link") not in links:
                raise ModelError(f"{label}: joint {name!r} <{end} link={el.get('link')!r}> "
                                 f"names no <link>")
            ends[end] = el.get("link")
        if ends["child"] in children:
            raise ModelError(f"{label}: link {ends['child']!r} is the child of two joints "
                             f"({children[ends['child']]!r} and {name!r}); not a tree")
        children[ends["child"]] = name
        if jtype in ("revolute", "prismatic"):
            limit = joint.find("limit")
            if limit is None:
                raise ModelError(f"{label}: joint {name!r} (type {jtype}) has no <limit> "
                                 f"element (URDF requires lower, upper, effort, velocity)")
            for attr in ("effort", "velocity"):
                _float_attr(limit, attr, f"joint {name!r}", label)
            for attr in ("lower", "upper"):
                if limit.get(attr) is not None:
                    _float_attr(limit, attr, f"joint {name!r}", label)
        axis = joint.find("axis")
        if axis is not None and jtype != "fixed":
            raw = (axis.get("xyz") or "").split()
            try:
                vec = np.array([float(x) for x in raw])
            except ValueError:
                vec = np.zeros(0)
            if vec.shape != (3,) or not np.all(np.isfinite(vec)) or not np.any(vec):
                raise ModelError(f"{label}: joint {name!r} <axis xyz={axis.get('xyz')!r}> "
                                 f"must be three finite numbers, not all zero")
    roots = [n for n in links if n not in children]
    if len(roots) != 1:
        raise ModelError(f"{label}: expected one root link, found {len(roots)}: "
                         f"{', '.join(map(repr, roots[:8]))}")
    # every link reachable from the root (no cycle)
    parent_of = {}
    for joint in root.findall("joint"):
        parent_of[joint.find("child").get("link")] = joint.find("parent").get("link")
    for link in links:
        seen, cur = set(), link
        while cur in parent_of:
            if cur in seen:
                raise ModelError(f"{label}: the joints form a cycle through link {link!r}")
            seen.add(cur)
            cur = parent_of[cur]


def _numbers(raw: str) -> list[float] | None:
    try:
        return [float(t) for t in raw.split()]
    except ValueError:
        return None


def check_numbers(root: etree._Element, label: str) -> None:
    """Counts and finiteness of every number in the file; limit ordering and signs.

    A non-finite number is refused in *any* attribute (not only the ones URDF defines),
    except those that hold names or paths.
    """
    for el in root.iter():
        if not isinstance(el.tag, str):
            continue
        for attr, raw in el.attrib.items():
            if attr in _TEXT_ATTRS:
                continue
            expected = _NUMERIC.get((el.tag, attr))
            vals = _numbers(raw)
            if vals is None:
                if expected is not None:
                    raise ModelError(f"{label}: {_owner(el)} <{el.tag} {attr}={raw!r}>: "
                                     f"not {'a number' if expected == 1 else f'{expected} numbers'}")
                continue
            if not all(math.isfinite(v) for v in vals):
                raise ModelError(f"{label}: {_owner(el)} <{el.tag} {attr}={raw!r}>: "
                                 f"non-finite number (every URDF number must be finite)")
            if expected is not None and len(vals) != expected:
                raise ModelError(f"{label}: {_owner(el)} <{el.tag} {attr}={raw!r}>: expected "
                                 f"{expected} number{'s' if expected > 1 else ''}, "
                                 f"got {len(vals)}")
    for joint in root.findall("joint"):
        limit = joint.find("limit")
        if limit is None or joint.get("type") == "fixed":
            continue
        name = joint.get("name")
        for attr in ("effort", "velocity"):
            if limit.get(attr) is not None and float(limit.get(attr)) < 0:
                raise ModelError(f"{label}: joint {name!r} <limit {attr}={limit.get(attr)!r}>: "
                                 f"must be >= 0 (0 or absent: no {attr} limit given)")
        lo, hi = limit.get("lower"), limit.get("upper")
        if joint.get("type") in ("revolute", "prismatic") and lo is not None \
                and hi is not None and float(lo) > float(hi):
            raise ModelError(f"{label}: joint {name!r} <limit lower={lo!r} upper={hi!r}>: "
                             f"lower > upper")


def warn_massless_links(root: etree._Element, label: str) -> list[str]:
    """Warn (one line) for each non-root link without ``<inertial>`` that has a child joint."""
    parents = {j.find("parent").get("link") for j in root.findall("joint")}
    children = {j.find("child").get("link") for j in root.findall("joint")}
    names = [link.get("name") for link in root.findall("link")
             if link.find("inertial") is None and link.get("name") in parents
             and link.get("name") in children]
    for name in names:
        warnings.warn(f"{label}: link {name!r} has no <inertial> but carries a child joint; "
                      f"it is taken as massless", ModelWarning, stacklevel=4)
    return names


def parse_yourdfpy(root: etree._Element, label: str) -> yourdfpy.Robot:
    """yourdfpy's object model of the (already checked) tree."""
    try:
        return yourdfpy.URDF._parse_robot(xml_element=root)
    except Exception as exc:  # yourdfpy raises assorted types on bad content
        msg = " ".join(str(exc).split())
        raise ModelError(f"{label}: yourdfpy cannot parse it: {type(exc).__name__}: {msg}") \
            from None


# ----------------------------------------------------------------------------------
# inertials
# ----------------------------------------------------------------------------------
def _inertia_text(I: np.ndarray) -> str:
    idx = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
    return " ".join(f"{k}={float(I[i, j]):g}" for k, (i, j) in zip(_INERTIA_KEYS, idx))


#: the largest link mass (kg) and principal moment (kg m²) accepted: beyond them a
#: value is a typo or a unit error, and the mass matrix loses its positive definiteness
#: to rounding (a 3e25 kg link made M's smallest eigenvalue -4e9, found by the property test)
MAX_LINK_MASS = 1e5
MAX_LINK_INERTIA = 1e6


def check_inertials(robot: yourdfpy.Robot, label: str) -> None:
    """Physical consistency of every link's inertial (parsed by yourdfpy)."""
    for link in robot.links:
        inertial = link.inertial
        if inertial is None:
            continue
        where = f"{label}: link {link.name!r} <inertial>"
        m = inertial.mass
        I = np.asarray(inertial.inertia, dtype=float) if inertial.inertia is not None else None
        if m is None or I is None or I.shape != (3, 3):
            raise ModelError(f"{where} is incomplete (needs <mass> and <inertia>)")
        if not math.isfinite(m) or not np.all(np.isfinite(I)):
            raise ModelError(f"{where} has a non-finite mass or inertia value")
        zero_tensor = not np.any(I)
        if m > MAX_LINK_MASS:
            raise ModelError(f"{where} <mass value={float(m):g}>: more than {MAX_LINK_MASS:g} kg "
                             f"(a unit error?)")
        if np.max(np.abs(I)) > MAX_LINK_INERTIA:
            raise ModelError(f"{where} <inertia {_inertia_text(I)}>: a moment above "
                             f"{MAX_LINK_INERTIA:g} kg m^2 (a unit error?)")
        if m < 0 or (m == 0 and not zero_tensor):
            raise ModelError(f"{where} <mass value={float(m):g}>: mass must be > 0 "
                             f"(mass 0 only for a massless frame with a zero inertia tensor)")
        if zero_tensor:
            continue  # massless frame link or point mass
        scale = float(np.max(np.abs(I)))
        eig = np.linalg.eigvalsh(I)
        if eig[0] <= 1e-12 * scale:
            raise ModelError(
                f"{where} <inertia {_inertia_text(I)}> is not positive definite "
                f"(principal moments {', '.join(f'{e:.6g}' for e in eig)})")
        a, b, c = eig
        if a + b < c * (1.0 - 1e-9):
            raise ModelError(
                f"{where} <inertia>: principal moments {a:.6g}, {b:.6g}, {c:.6g} violate "
                f"the triangle inequality ({a:.6g} + {b:.6g} < {c:.6g})")


# ----------------------------------------------------------------------------------
# what Pinocchio gets
# ----------------------------------------------------------------------------------
def pinocchio_xml(root: etree._Element) -> tuple[str, list[str]]:
    """XML for Pinocchio: continuous joints -> revolute (limits fixed up afterwards)."""
    root = copy.deepcopy(root)  # private copy
    converted = []
    for joint in root.findall("joint"):
        if joint.get("type") != "continuous":
            continue
        joint.set("type", "revolute")
        limit = joint.find("limit")
        if limit is None:
            limit = etree.SubElement(joint, "limit")
        limit.set("lower", "0")
        limit.set("upper", "0")
        for attr in ("effort", "velocity"):
            if limit.get(attr) is None:
                limit.set(attr, "0")  # placeholder, set after building
        converted.append(joint.get("name"))
    return etree.tostring(root, encoding="unicode"), converted


def declared_efforts(root: etree._Element) -> dict[str, tuple[float | None, float | None]]:
    """Per movable joint: (effort, velocity) as the file gives them, None when absent or 0.

    URDF files write ``effort="0"`` for "no limit given" (example-robot-data's double
    pendulum); mmctl treats 0 like an absent attribute.
    """
    out = {}
    for joint in root.findall("joint"):
        if joint.get("type") == "fixed":
            continue
        limit = joint.find("limit")
        vals = []
        for attr in ("effort", "velocity"):
            raw = limit.get(attr) if limit is not None else None
            v = float(raw) if raw is not None else 0.0
            vals.append(v if v > 0 else None)
        out[joint.get("name")] = (vals[0], vals[1])
    return out


def mmctl_gravity(root: etree._Element, label: str) -> np.ndarray | None:
    """The ``<mmctl gravity="gx gy gz"/>`` world gravity of the file, or None."""
    els = root.findall(MMCTL_ELEMENT)
    if not els:
        return None
    if len(els) > 1:
        raise ModelError(f"{label}: more than one <{MMCTL_ELEMENT}> element")
    raw = els[0].get("gravity")
    if raw is None:
        return None
    g = np.array(_numbers(raw) or [], dtype=float)  # counts/finiteness: check_numbers
    return g
