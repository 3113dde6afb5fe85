"""Atomic file writes and the one JSON converter, shared by every layer that writes results.

Each writer puts the data in a temporary file in the target's folder, flushes and
fsyncs it, and moves it into place with :func:`os.replace`: a reader (or a crash) sees
either the previous complete file or the new complete file, never a half-written one.
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _read_umask()  # read once at import (os.umask is process-global)


@contextlib.contextmanager
def _replacing(path: Path, suffix: str):
    """Yield the name of a new temporary file beside ``path`` (usual permissions),
    moved onto ``path`` when the block succeeds and removed when it fails."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)  # mkstemp creates 0600; give the usual mode
    finally:
        os.close(fd)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _fsync(name: str) -> None:
    with open(name, "rb") as fh:
        os.fsync(fh.fileno())


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; creates the parent folder."""
    path = Path(path)
    with _replacing(path, ".tmp") as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """UTF-8 text version of :func:`atomic_write_bytes`."""
    return atomic_write_bytes(path, text.encode("utf-8"))


#: how ±infinity is written in mmctl's JSON files (strict JSON has no inf)
JSON_INF, JSON_NEG_INF = "inf", "-inf"


def to_jsonable(obj):
    """The one converter of mmctl data into strict JSON values (every JSON file mmctl
    writes goes through it: meta.json, metrics.json, claims.json, summary.json).

    numpy arrays and tuples -> lists; numpy scalars -> ``int``/``float``/``bool``;
    ``Path`` -> ``str``; dict keys -> ``str``; **NaN -> ``None`` (null)**;
    **+inf / -inf -> the strings ``"inf"`` / ``"-inf"``**. :func:`from_jsonable` reads
    the strings back as floats, so the two strings are reserved: a text value that is
    exactly ``"inf"`` or ``"-inf"`` reads back as a number. Anything else raises
    ``TypeError``."""
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        x = float(obj)
        if math.isnan(x):
            return None
        if math.isinf(x):
            return JSON_INF if x > 0 else JSON_NEG_INF
        return x
    if isinstance(obj, Path):
        return str(obj)
    if obj is None or isinstance(obj, str):
        return obj
    raise TypeError(f"cannot convert {type(obj).__name__} to JSON: {obj!r}")


def from_jsonable(obj):
    """Inverse of :func:`to_jsonable` on parsed JSON: the strings ``"inf"`` /
    ``"-inf"`` become ``math.inf`` / ``-math.inf`` (nested dicts and lists too);
    null stays ``None`` (a NaN written out cannot be told from a missing value)."""
    if isinstance(obj, dict):
        return {k: from_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [from_jsonable(v) for v in obj]
    if obj == JSON_INF:
        return math.inf
    if obj == JSON_NEG_INF:
        return -math.inf
    return obj


def dumps_json(obj, *, indent: int | None = 2) -> str:
    """``obj`` as strict JSON text (:func:`to_jsonable`; never NaN/Infinity tokens)."""
    return json.dumps(to_jsonable(obj), indent=indent, allow_nan=False)


def read_json(path: str | os.PathLike):
    """Parse a JSON file written by mmctl (:func:`from_jsonable` applied)."""
    return from_jsonable(json.loads(Path(path).read_text(encoding="utf-8")))


def atomic_write_json(path: str | os.PathLike, obj) -> Path:
    """``obj`` as strict, indented JSON (:func:`to_jsonable`), written atomically."""
    return atomic_write_text(path, dumps_json(obj) + "\n")


def atomic_save_npz(path: str | os.PathLike, arrays: dict) -> Path:
    """``np.savez_compressed`` into ``path`` atomically."""
    path = Path(path)
    with _replacing(path, ".npz") as tmp:
        np.savez_compressed(tmp, **arrays)
        _fsync(tmp)
    return path
