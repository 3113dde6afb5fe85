"""Small validators used by the frozen parameter dataclasses.

Each raises :class:`mmctl.errors.ParameterError` naming the field and the value.
"""
from __future__ import annotations

import math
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
#: random states per arm of ``mmctl validate --states``
MAX_VALIDATE_STATES = 10_000_000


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
