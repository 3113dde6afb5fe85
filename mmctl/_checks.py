"""Small validators used by the frozen parameter dataclasses.

Each raises :class:`mmctl.errors.ParameterError` naming the field and the value.
"""
from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from .errors import ParameterError

# ------------------------------------------------------------------ size limits
# Checked up front (scenario load, CLI options), before anything is allocated; every
# message names the limit. They bound memory and run time to what a 2-core machine
# can hold, with a wide margin over the shipped experiments (350 000 steps, 35 001
# log samples, L = 10, Tw/dt = 50).

#: simulation steps (duration / dt)
MAX_STEPS = 100_000_000
#: logged samples (duration / log_dt + 1)
MAX_LOG_SAMPLES = 2_000_000
#: experience-replay length L of the learners
MAX_REPLAY = 10_000
#: samples in one IRL window (Tw / dt)
MAX_WINDOW_SAMPLES = 1_000_000
#: largest magnitude of any number in a scenario file (a gain of 1e300 only overflows)
MAX_MAGNITUDE = 1e9
#: ``mmctl validate``: random states per arm at most (``--states``, checked before
#: anything is allocated), and the default tolerance of its comparisons
MAX_STATES = 100_000
DEFAULT_TOLERANCE = 1e-9
#: the largest formation a scenario may describe (issue 10 runs 2000 arms), and the
#: most edges its communication graph may list
MAX_ARMS = 100_000
MAX_EDGES = 1_000_000


def bounded_count(what: str, count: float, limit: int) -> int:
    """``count`` (a float, possibly huge or non-finite) as an int, or a ParameterError
    saying ``what`` exceeds ``limit``. Use it before allocating ``count`` of anything."""
    if not math.isfinite(count) or count > limit:
        shown = f"{count:.3g}" if math.isfinite(count) else str(count)
        raise ParameterError(f"{what} = {shown} exceeds the limit of {limit:,}")
    return int(round(count))


def _owner(owner: str) -> str:
    return f"{owner}." if owner else ""


def positive(owner: str, name: str, value: Any) -> None:
    """Require a finite scalar > 0."""
    if not _is_real(value) or not math.isfinite(value) or value <= 0:
        raise ParameterError(f"{_owner(owner)}{name} must be a finite number > 0, got {value!r}")


def nonnegative(owner: str, name: str, value: Any) -> None:
    """Require a finite scalar >= 0."""
    if not _is_real(value) or not math.isfinite(value) or value < 0:
        raise ParameterError(f"{_owner(owner)}{name} must be a finite number >= 0, got {value!r}")


def finite(owner: str, name: str, value: Any) -> None:
    """Require a finite real scalar."""
    if not _is_real(value) or not math.isfinite(value):
        raise ParameterError(f"{_owner(owner)}{name} must be a finite number, got {value!r}")


def positive_int(owner: str, name: str, value: Any, minimum: int = 1) -> None:
    """Require an integer >= minimum (bool is rejected)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ParameterError(f"{_owner(owner)}{name} must be an integer >= {minimum}, got {value!r}")


def choice(owner: str, name: str, value: Any, options: tuple[str, ...]) -> None:
    """Require one of a fixed set of strings."""
    if value not in options:
        raise ParameterError(
            f"{_owner(owner)}{name} must be one of {', '.join(map(repr, options))}, got {value!r}")


def _is_real(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)


# ------------------------------------------------------------------ runs, frames, files
#: runs of one campaign (``mmctl sweep``) or cases of one robustness matrix
#: (``mmctl robustness``); ``--max-runs`` raises it on purpose
MAX_RUNS = 10_000
#: numbers drawn by one random axis of a campaign (samples x entries of a vector)
MAX_DRAWN_VALUES = 10_000_000
#: animation frames of one ``mmctl view`` (duration x fps + 1)
MAX_VIEW_FRAMES = 100_000
#: nesting depth of a JSON file mmctl reads back (meta.json, metrics.json: 4 or 5 deep)
MAX_JSON_DEPTH = 64
#: bytes of one path component and of a whole path (Linux NAME_MAX and PATH_MAX - 1)
NAME_MAX, PATH_MAX = 255, 4095

#: characters a folder name may not hold (besides path separators)
_BAD_NAME_CHARS = "".join(map(chr, range(32))) + "/\\:*?\"<>|"
_MAX_NAME_CHARS = 100


def folder_name_problem(name: Any) -> str | None:
    """The one rule for a name that becomes a result folder (a scenario's ``name``
    -> ``results/<name>/``, a campaign's -> ``results/campaigns/<name>/``, a run id):
    None when ``name`` is a plain folder name (a non-empty string, no path separator or
    special character, not absolute, not ``.``/``..``, no leading dot, at most 100
    characters, no leading or trailing spaces), else the problem in words."""
    if not isinstance(name, str):
        kind = ("a boolean" if isinstance(name, bool) else "an integer" if isinstance(name, int)
                else "a float" if isinstance(name, float) else "a list"
                if isinstance(name, (list, tuple)) else "a table" if isinstance(name, dict)
                else type(name).__name__)
        return f"must be a string (a plain folder name), not {kind}"
    if not name.strip():
        return "must be a plain folder name, not empty"
    if any(c in _BAD_NAME_CHARS for c in name) or os.path.isabs(name) \
            or name.startswith("~"):
        return "must be a plain folder name: no path separators or special characters"
    if name in (".", "..") or name.startswith("."):
        return "must be a plain folder name, not starting with '.'"
    if len(name) > _MAX_NAME_CHARS or name != name.strip():
        return (f"must be a plain folder name of at most {_MAX_NAME_CHARS} characters, no "
                f"leading or trailing spaces")
    return None


def path_problem(raw: str) -> str | None:
    """None when the file system can take ``raw`` as a path (no NUL, every component at
    most NAME_MAX bytes, the whole at most PATH_MAX bytes), else the problem; check it
    before ``stat``/``open`` so ENAMETOOLONG never reaches the user as a traceback."""
    if "\x00" in raw:
        return "a path cannot hold a NUL character"
    try:
        data = raw.encode("utf-8", "surrogateescape")
    except UnicodeEncodeError:
        return "the path is not valid text"
    if len(data) > PATH_MAX:
        return f"the path is too long ({len(data)} bytes, at most {PATH_MAX})"
    longest = max((len(p) for p in data.split(b"/")), default=0)
    if longest > NAME_MAX:
        return f"a component of the path is too long ({longest} bytes, at most {NAME_MAX})"
    return None


def shown(text: str, limit: int = 60) -> str:
    """``repr(text)`` shortened to about ``limit`` characters (a huge value still gives
    a readable line)."""
    if len(text) <= limit:
        return repr(text)
    return repr(text[:limit]) + f"... ({len(text)} characters)"


def json_depth(obj: Any) -> int:
    """Nesting depth of parsed JSON (iterative: never a RecursionError)."""
    depth, stack = 0, [(obj, 1)]
    while stack:
        node, d = stack.pop()
        if isinstance(node, (dict, list)):
            depth = max(depth, d)
            stack.extend((v, d + 1) for v in (node.values() if isinstance(node, dict) else node))
    return depth
#: worker processes of one command (``--workers``)
MAX_WORKERS = 256


def toml_error(exc: Exception, text: str) -> str:
    """tomllib's message on one line, with the line of the file it points at when it
    does not say which key (``Cannot overwrite a value (at line 3, column 7)``)."""
    msg = " ".join(str(exc).split())
    import re
    m = re.search(r"at line (\d+)", msg)
    if m and ("overwrite" in msg or "declare" in msg):
        lines = text.splitlines()
        k = int(m.group(1))
        if 1 <= k <= len(lines):
            msg += f": {lines[k - 1].strip()[:80]!r} (a key or table given twice)"
    return msg


#: the largest .npz :func:`npz_size_problem` lets a loader decompress (bytes, all arrays
#: together; ``MMCTL_MAX_TRAJECTORY_BYTES`` raises it)
MAX_NPZ_BYTES = 4 << 30


def npz_size_problem(path) -> str | None:
    """What is wrong with an .npz before anything is decompressed (None: nothing): a
    member that is not an array file, whose header's shape and dtype do not match the
    archive's size for it, or arrays that together exceed :data:`MAX_NPZ_BYTES` (a
    corrupt or hostile file must not fill the memory)."""
    import os
    import zipfile

    import numpy as np
    fmt = np.lib.format
    limit = int(os.environ.get("MMCTL_MAX_TRAJECTORY_BYTES", MAX_NPZ_BYTES))
    total = 0
    try:
        with zipfile.ZipFile(path) as zf:
            for info in zf.infolist():
                with zf.open(info) as f:
                    version = fmt.read_magic(f)
                    if version == (1, 0):
                        shape, _, dtype = fmt.read_array_header_1_0(f)
                    elif version == (2, 0):
                        shape, _, dtype = fmt.read_array_header_2_0(f)
                    else:
                        return f"{path}: {info.filename} is an .npy version {version} file"
                    header = f.tell()
                if dtype.hasobject:
                    return f"{path}: {info.filename} holds Python objects (not an mmctl array)"
                nbytes = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
                if nbytes + header != info.file_size:
                    return (f"{path}: {info.filename} declares {shape} {dtype} ({nbytes} "
                            f"bytes) but the archive holds {info.file_size - header}: a "
                            f"corrupt file")
                total += nbytes
    except Exception as exc:  # not a zip, truncated, a bad header
        return f"{path} cannot be read: {exc}"
    if total > limit:
        return (f"{path}: its arrays take {total / 2**30:.1f} GiB, more than the "
                f"{limit / 2**30:.1f} GiB limit (set MMCTL_MAX_TRAJECTORY_BYTES to read it)")
    return None
