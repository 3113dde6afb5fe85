"""Atomic file writes, result folders and the one JSON converter, shared by every layer
that writes results.

Each file writer puts the data in a temporary file in the target's folder, flushes and
fsyncs it, and moves it into place with :func:`os.replace`: a reader (or a crash) sees
either the previous complete file or the new complete file, never a half-written one.

A whole result folder is written with :func:`staged_dir` (a fresh folder beside the
target, swapped in by directory renames at the end), so a folder holding ``COMPLETE``
holds exactly one run's files; :func:`check_out_dir` checks an output folder before
any work starts.
"""
from __future__ import annotations

import contextlib
import errno
import fnmatch
import glob
import json
import math
import os
import shutil
import stat
import tempfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ._checks import path_problem, shown
from .errors import ParameterError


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


# --------------------------------------------------------------------------- folders
#: the marker file of a finished result folder
MARKER = "COMPLETE"
#: names (fnmatch patterns) of the files a result folder of ``mmctl run`` holds; a
#: folder holding only these (or holding the marker) is mmctl's and may be replaced
RUN_FILES = (MARKER, "meta.json", "metrics.json", "trajectory.npz", "scenario.toml",
             "fig[0-9][0-9]*.png",
             "formation*.html", ".*.tmp", ".*.npz", ".*.png", ".*.html")
_STAGE, _OLD = "staging", "old"
#: room the staging names need beside the target's own name (NAME_MAX is 255 bytes)
_NAME_ROOM = 40


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _side_name(target: Path, kind: str) -> str:
    return f".{target.name}.{kind}-{os.getpid()}-"


def clean_stale(target: str | os.PathLike) -> list[Path]:
    """Remove the staging / set-aside folders a killed writer left beside ``target``
    (``.<name>.staging-<pid>-*``, ``.<name>.old-<pid>-*`` whose process is gone);
    returns what was removed. Folders of a live writer are left alone."""
    target = Path(target)
    removed = []
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        return removed
    for kind in (_STAGE, _OLD):
        head = f".{target.name}.{kind}-"
        for p in parent.glob(f"{glob.escape(head)}*"):
            pid = p.name[len(head):].partition("-")[0]
            if pid.isdigit() and not _pid_alive(int(pid)):
                shutil.rmtree(p, ignore_errors=True)
                removed.append(p)
    return removed


def _is_ours(folder: Path, ours: tuple[str, ...]) -> bool:
    names = [p.name for p in folder.iterdir()]
    return (not names or MARKER in names
            or all(any(fnmatch.fnmatchcase(n, pat) for pat in ours) for n in names))


def _stat_or_none(path: Path) -> os.stat_result | None:
    """``os.stat(path)``, or None where :meth:`Path.exists` would say it is absent."""
    try:
        return os.stat(path)
    except OSError as exc:
        if exc.errno not in (errno.ENOENT, errno.ENOTDIR, errno.EBADF, errno.ELOOP):
            raise
        return None


def _same_file(a: os.stat_result | None, b: os.stat_result | None) -> bool:
    return a is not None and b is not None and (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


def check_out_dir(target: str | os.PathLike, *, force: bool = False,
                  ours: tuple[str, ...] = RUN_FILES, option: str = "--out") -> Path:
    """Check, before any work, that ``target`` can become a result folder; create its
    parent. Raises :class:`~mmctl.errors.ParameterError` (one line, naming ``option``
    and the folder) for an empty name, an existing file, a parent that is a file or
    cannot be created or written, a name too long for the file system, or a folder
    holding files mmctl did not write (unless ``force``)."""
    raw = _path_text(target, option, "folder")
    target = Path(raw)
    if target.name in ("", ".", "..") or target.resolve() == Path.cwd().resolve() \
            or target.resolve() == Path(target.resolve().anchor):
        raise ParameterError(f"{option} {raw}: give a folder of its own (not the working "
                             f"folder, '..' or the root)")
    # one stat: a concurrent writer may move the folder aside between two checks
    # (staged_dir), and a folder that vanished meanwhile is simply absent
    st = _stat_or_none(target)
    is_dir = None if st is None else stat.S_ISDIR(st.st_mode)
    if is_dir is False:
        raise ParameterError(f"{option} {raw}: exists and is not a folder")
    _writable_parent(target, f"{option} {raw}")
    if is_dir:
        if not force and not os.access(target, os.W_OK | os.X_OK) \
                and _same_file(_stat_or_none(target), st):      # not a folder swapped in
            raise ParameterError(f"{option} {raw}: the folder is not writable")
        try:
            theirs = not force and not _is_ours(target, ours)
        except FileNotFoundError:
            theirs = False
        if theirs:
            raise ParameterError(f"{option} {raw}: the folder holds files mmctl did not write; "
                                 f"choose another folder or pass --force to replace it")
    return target


def _first_file(p: Path) -> Path:
    for q in [p, *p.parents]:
        if q.exists():
            return q
    return p


@contextlib.contextmanager
def staged_dir(target: str | os.PathLike, *, force: bool = False,
               ours: tuple[str, ...] = RUN_FILES, marker: str | None = MARKER):
    """Write a result folder as one unit: ``with staged_dir(target) as tmp: ...``.

    ``tmp`` is a fresh empty folder beside ``target`` (``.<name>.staging-<pid>-*``);
    write every file of the result into it. When the block ends normally the marker
    file (``COMPLETE``, unless ``marker=None``) is written into ``tmp``, then ``tmp``
    replaces ``target`` by directory renames: the old ``target`` (if any) is renamed
    aside (``.<name>.old-<pid>-*``), ``tmp`` is renamed to ``target``, the old one is
    removed. So ``target`` always holds exactly one writer's files, and the marker
    marks a whole result; a concurrent writer's swap is retried, never merged. If the
    block raises (or the process is interrupted), ``tmp`` is removed and ``target`` is
    left as it was; folders left by a killed writer are removed by the next call
    (:func:`clean_stale`).

    Before anything, :func:`check_out_dir` checks ``target`` (``force`` allows
    replacing a folder holding files mmctl did not write; ``ours`` are the fnmatch
    patterns of the files an mmctl folder of this kind holds). Returns (yields) the
    staging folder as a :class:`~pathlib.Path`; the caller writes relative to it.
    """
    target = check_out_dir(target, force=force, ours=ours)
    clean_stale(target)
    parent = target.parent
    tmp = Path(tempfile.mkdtemp(prefix=_side_name(target, _STAGE), dir=parent))
    os.chmod(tmp, 0o777 & ~_UMASK)
    try:
        yield tmp
        if marker:
            atomic_write_text(tmp / marker, "")
        _swap_in(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _swap_in(tmp: Path, target: Path, attempts: int = 20) -> None:
    """Rename ``tmp`` onto ``target``, moving an existing ``target`` aside first."""
    for _ in range(attempts):
        old = None
        if target.exists() or target.is_symlink():
            old = Path(tempfile.mkdtemp(prefix=_side_name(target, _OLD), dir=target.parent))
            try:
                os.replace(target, old / "x")    # move aside (inside a fresh folder)
            except FileNotFoundError:             # another writer moved it first
                pass
        try:
            os.rename(tmp, target)
        except OSError as exc:
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
            if exc.errno in (errno.EEXIST, errno.ENOTEMPTY):   # another writer won: retry
                continue
            raise
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        _fsync_dir(target.parent)
        return
    raise OSError(errno.EBUSY, f"could not replace {target}: other writers keep replacing it")


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def check_out_file(path: str | os.PathLike, *, option: str = "--out") -> Path:
    """Check, before any work, that a single output file can be written at ``path``
    (not empty, not a folder, a parent that is a folder or can be created and is
    writable, a name the file system accepts); creates the parent."""
    raw = _path_text(path, option, "file")
    p = Path(raw)
    if p.is_dir():
        raise ParameterError(f"{option} {raw}: is a folder, give a file name")
    _writable_parent(p, f"{option} {raw}")
    return p


def _path_text(path: str | os.PathLike, option: str, what: str) -> str:
    raw = os.fspath(path)
    if not raw.strip():
        raise ParameterError(f"{option} {raw!r}: give a {what} name")
    problem = path_problem(raw)
    if problem:
        raise ParameterError(f"{option} {shown(raw)}: {problem}")
    return raw


def check_folder(path: str | os.PathLike, *, option: str = "--out") -> Path:
    """Check, before any work, that files can be written into the folder ``path``
    (created if missing; it may be the working folder); for writers of plain files
    such as ``mmctl urdf``, not for result folders (see :func:`check_out_dir`)."""
    raw = _path_text(path, option, "folder")
    p = Path(raw)
    if p.exists() and not p.is_dir():
        raise ParameterError(f"{option} {raw}: exists and is not a folder")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise ParameterError(f"{option} {raw}: {_first_file(p)} is a file, not a folder") from None
    except OSError as exc:
        raise ParameterError(f"{option} {raw}: cannot create it: {exc.strerror or exc}") from None
    _probe(p, f"{option} {raw}", f".probe-{os.getpid()}-")
    return p


def _writable_parent(path: Path, label: str) -> None:
    """``path``'s name fits the file system and its parent is (or can be made) a
    writable folder; creates the parent. ``label`` starts every message."""
    if len(path.name.encode()) + _NAME_ROOM > 255:
        raise ParameterError(f"{label}: the name is too long (at most "
                             f"{255 - _NAME_ROOM} bytes)")
    parent = path.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise ParameterError(f"{label}: {_first_file(parent)} is a file, not a folder") from None
    except OSError as exc:
        raise ParameterError(f"{label}: cannot create {parent}: {exc.strerror or exc}") from None
    _probe(parent, label, f".{path.name}.probe-{os.getpid()}-")


def _probe(folder: Path, label: str, prefix: str) -> None:
    """Create and remove a folder in ``folder``: the one test of writability that
    holds everywhere (root, /proc, read-only mounts, ACLs)."""
    try:
        probe = tempfile.mkdtemp(prefix=prefix, dir=folder)
    except OSError as exc:
        raise ParameterError(f"{label}: cannot write in {folder}: "
                             f"{exc.strerror or exc}") from None
    os.rmdir(probe)
