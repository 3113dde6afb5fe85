"""Scenario files that hold only what differs: ``extends`` and ``--set``.

**extends.** A scenario file may start with ``extends = "any-arm"`` (a shipped
scenario, :data:`BUILTIN`) or ``extends = "base.toml"`` (a path, relative to the file
that names it). The file then holds only what differs from its base:
:func:`merge_tables` merges tables key by key (``[qppc] Ta = 10`` keeps the base's
``beta0``; ``[surface.agitsmc] a1`` keeps the other gains), and any other value -- a
number, a string, a list, ``[[faults]]`` -- replaces the base's as a whole. A base may
extend another one (a chain); a file reached twice is a cycle and an error. ``name``
and ``description`` describe one file and are not inherited: without ``name`` the
scenario is named after its own file (so its results go to ``results/<stem>/``).

**--set.** ``SECTION.KEY=VALUE`` (``qppc.Ta=10``, ``surface.agitsmc.a1=50``,
``formation.arms='["my.urdf"]*4'``, ``name=try2``): VALUE is read as a TOML value, and
anything that is not one is taken as a string (``surface.kind=case1``); ``LIST*n``
repeats a list n times (lists only). :func:`parse_sets` turns the options into one
``{section: {key: value}}`` dict merged over the resolved file (:func:`merge_tables`);
the result is validated like a file, and :func:`blame_set` names the ``--set`` option
in the one-line message when the problem is at the key it set.

This module works on plain dicts (the parsed TOML); :func:`mmctl.sim.scenario.load_scenario`
calls it and validates the result, which is then the scenario's ``raw``: what a run
records and what ``with_overrides`` starts from.
"""
from __future__ import annotations

import re
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from .._checks import MAX_ARMS, toml_error
from ..errors import ScenarioError
from .schema import toml_repr

__all__ = ["BUILTIN", "builtin_path", "read_toml", "shipped_scenarios", "merge_tables",
           "resolve_extends", "parse_set", "parse_sets", "blame_set", "EXTENDS"]

#: scenarios shipped with the package (``mmctl run NAME``, ``extends = "NAME"``)
BUILTIN = ("paper", "paper-literal", "ur5-formation", "any-arm", "paper-networked",
           "any-arm-networked")

#: the top-level key naming a file's base
EXTENDS = "extends"

#: keys that describe one file and are not inherited through ``extends``
_OWN_KEYS = ("name", "description")

#: the most entries ``LIST*n`` may produce
MAX_REPEAT_ENTRIES = 10 * MAX_ARMS


def builtin_path(name: str) -> Path:
    """Path of a scenario shipped in the package."""
    ref = resources.files("mmctl.scenarios").joinpath(f"{name}.toml")
    return Path(str(ref))


def read_toml(path: Path) -> dict:
    """Parse a TOML file that must be UTF-8 text (a leading byte-order mark is fine)."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not a UTF-8 text file (byte 0x{data[exc.start]:02x} at "
                            f"offset {exc.start})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: invalid TOML: {toml_error(exc, text)}") from None
    except RecursionError:
        raise ScenarioError(f"{path}: invalid TOML: nested too deeply") from None


def shipped_scenarios() -> list[tuple[str, str]]:
    """(name, description) of every shipped scenario, in :data:`BUILTIN` order."""
    out = []
    for name in BUILTIN:
        raw = read_toml(builtin_path(name))
        out.append((name, str(raw.get("description", ""))))
    return out


# --------------------------------------------------------------------------- merging
def merge_tables(base: dict, over: dict) -> dict:
    """``over`` on top of ``base``: a table present in both is merged key by key
    (recursively); any other value of ``over`` replaces the base's whole (a list is
    replaced, never appended to). Neither argument is modified."""
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge_tables(out[k], v)
        else:
            out[k] = v
    return out


def _base_path(value: Any, path: Path) -> Path:
    """The file ``extends = value`` of the file ``path`` names."""
    where = f"{path}: {EXTENDS} = {toml_repr(value)}"
    if not isinstance(value, str) or not value.strip() or "\x00" in value:
        raise ScenarioError(f"{where}: give a shipped scenario ({', '.join(BUILTIN)}) or "
                            f"a .toml path relative to this file")
    if value in BUILTIN:
        return builtin_path(value)
    if value.endswith(".toml") or "/" in value or "\\" in value:
        p = Path(value)
        p = p if p.is_absolute() else path.parent / p
        if not p.is_file():
            what = "is a folder, not a scenario file" if p.is_dir() else "not found"
            raise ScenarioError(f"{where}: {p} {what}")
        return p
    raise ScenarioError(f"{where}: unknown scenario (shipped: {', '.join(BUILTIN)}; "
                        f"a file is named by a path ending in .toml)")


def resolve_extends(raw: dict, path: Path, _chain: tuple[Path, ...] = ()) -> tuple[dict, tuple]:
    """``raw`` (the parsed file ``path``) with its ``extends`` chain merged in, base
    first. Returns (the merged dict, without ``extends``; the chain of base files,
    nearest first). A cycle or an unknown base is one :class:`ScenarioError` line."""
    path = Path(path)
    if EXTENDS not in raw:
        return raw, ()
    here = _key(path)
    chain = _chain or (here,)
    base_path = _base_path(raw[EXTENDS], path)
    key = _key(base_path)
    if key in chain:
        loop = " -> ".join(str(p) for p in (*chain, key))
        raise ScenarioError(f"{path}: {EXTENDS} = {toml_repr(raw[EXTENDS])}: a cycle "
                            f"({loop})")
    base_raw = read_toml(base_path)
    if not isinstance(base_raw, dict):        # pragma: no cover - tomllib gives a dict
        raise ScenarioError(f"{base_path}: a scenario must be a TOML table")
    base, bases = resolve_extends(base_raw, base_path, (*chain, key))
    base = {k: v for k, v in base.items() if k not in _OWN_KEYS}
    own = {k: v for k, v in raw.items() if k != EXTENDS}
    return merge_tables(base, own), (base_path, *bases)


def _key(p: Path) -> Path:
    try:
        return Path(p).resolve()
    except OSError:                            # pragma: no cover - e.g. a loop of links
        return Path(p).absolute()


# --------------------------------------------------------------------------- --set
_PART = re.compile(r"[A-Za-z_][A-Za-z0-9_-]*")
_REPEAT = re.compile(r"(.*\S)\s*\*\s*(\d+)", re.S)
_NOT_TOML = object()


def _toml_value(text: str) -> Any:
    try:
        doc = tomllib.loads(f"v = {text}")
    except tomllib.TOMLDecodeError:
        return _NOT_TOML
    return doc["v"] if set(doc) == {"v"} else _NOT_TOML


def parse_value(text: str, option: str = "--set") -> Any:
    """A ``--set`` VALUE: a TOML value, ``LIST*n``, or else the text as a string."""
    m = _REPEAT.fullmatch(text)
    if m:
        left = _toml_value(m.group(1))
        if left is not _NOT_TOML:
            if not isinstance(left, list):
                raise ScenarioError(f"{option}: the *n repetition applies to a list only "
                                    f"(e.g. [\"ur5\"]*4), not to {toml_repr(left)}")
            n = int(m.group(2))
            if n < 1 or len(left) * n > MAX_REPEAT_ENTRIES or not left:
                raise ScenarioError(f"{option}: {toml_repr(left)}*{n} must give 1.."
                                    f"{MAX_REPEAT_ENTRIES} entries")
            return left * n
    v = _toml_value(text)
    return text if v is _NOT_TOML else v


def parse_set(item: str, top_keys) -> tuple[tuple[str, ...], Any]:
    """``SECTION[.SUB].KEY=VALUE`` -> (the key path, the value)."""
    option = f"--set {item}"
    dotted, sep, text = item.partition("=")
    dotted = dotted.strip()
    if not sep or not dotted:
        raise ScenarioError(f"{option}: expected SECTION.KEY=VALUE, e.g. --set qppc.Ta=10")
    parts = tuple(p.strip() for p in dotted.split("."))
    for p in parts:
        if not _PART.fullmatch(p):
            raise ScenarioError(f"{option}: {dotted!r} is not a dotted key such as "
                                f"qppc.Ta or surface.agitsmc.a1")
    if parts[0] not in top_keys:
        what = "section" if len(parts) > 1 else "key"
        raise ScenarioError(f"{option}: unknown {what} {parts[0]!r} (known: "
                            f"{', '.join(top_keys)})")
    return parts, parse_value(text.strip(), option)


def parse_sets(items, top_keys) -> tuple[dict, list[tuple[str, tuple[str, ...]]]]:
    """Every ``--set`` option as one nested override dict (a later option for the
    same key wins), and the (option text, key path) pairs for :func:`blame_set`."""
    over: dict = {}
    parsed = []
    for item in items or ():
        parts, value = parse_set(item, top_keys)
        node = over
        for p in parts[:-1]:
            if not isinstance(node.get(p), dict):
                node[p] = {}
            node = node[p]
        node[parts[-1]] = value
        parsed.append((item, parts))
    return over, parsed


def blame_set(message: str, source: str, parsed) -> str:
    """A validation ``message`` of the file + --set result, with the ``--set`` option
    named instead of the file when the problem is at a key an option set (the last
    such option); otherwise the file, noting the options applied."""
    body = message[len(source) + 2:] if message.startswith(source + ": ") else message
    for item, parts in reversed(parsed):
        if _names_key(body, parts):
            return f"--set {item}: {body}"
    if parsed:
        opts = " ".join(f"--set {item}" for item, _ in parsed)
        return f"{source} (with {opts}): {body}"
    return message


def _names_key(body: str, parts: tuple[str, ...]) -> bool:
    if len(parts) == 1:
        k = parts[0]
        return (body.startswith((f"{k} =", f"{k}[", f"[{k}]", f"[[{k}]]", f"[{k}.")) or
                f"top-level key {k!r}" in body)
    where, key = f"[{'.'.join(parts[:-1])}]", parts[-1]
    if body.startswith(f"{'.'.join(parts[:-1])} = ") and len(parts) == 2:
        return True                               # the section itself is not a table
    if body.startswith(f"[{'.'.join(parts)}]"):    # a whole table that was set
        return True
    return any(body.startswith(f"{where}{tail}") for tail in
               (f" {key} =", f" {key}[", f" {key} (", f" {key}:", f": unknown key {key!r}"))
