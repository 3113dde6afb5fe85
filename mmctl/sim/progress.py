"""A minimal progress bar: drawn on a terminal, silent otherwise."""
from __future__ import annotations

import math
import sys
import time


class Progress:
    """``Progress(total, enabled=None)``: ``enabled=None`` draws only when stderr is a
    tty; ``update(k)`` redraws at most 10 times a second; ``close()`` ends the line.

    The ETA is ``(total - k) / rate``, the rate measured from a reference step: the
    step given to ``start(k)``, or, if ``start`` was not called, the first ``update``
    (a loop that draws after its first step has then already paid the JIT
    compilation, which the ETA must not count). It reads ``--`` until a rate exists
    (never ``nan``). "elapsed" is the wall time since construction (or since
    ``start``).
    """

    def __init__(self, total: int, *, enabled: bool | None = None, label: str = "",
                 stream=None, width: int = 30):
        self.stream = stream or sys.stderr
        self.enabled = (self.stream.isatty() if enabled is None else bool(enabled))
        self.total, self.label, self.width = max(1, int(total)), label, width
        self._last = 0.0
        self._drawn = False
        self._t_origin = time.perf_counter()
        self._t0, self._k0, self._started = self._t_origin, 0, False

    def start(self, k: int = 0) -> Progress:
        """(Re)start the clock now, at step ``k`` (call it after the warm-up); returns
        self."""
        self._t_origin = self._t0 = time.perf_counter()
        self._k0, self._started = int(k), True
        self._last = 0.0
        return self

    def eta(self, k: int, now: float | None = None) -> float | None:
        """Seconds left at step ``k`` from the rate since the reference step, or None
        while no step has been timed."""
        now = time.perf_counter() if now is None else now
        el, done = now - self._t0, k - self._k0
        if el <= 0 or done <= 0:
            return None
        eta = (self.total - k) / (done / el)
        return max(0.0, eta) if math.isfinite(eta) else None

    def line(self, k: int, now: float | None = None) -> str:
        """The text of the bar at step ``k``."""
        now = time.perf_counter() if now is None else now
        frac = min(1.0, max(0.0, k / self.total))
        fill = int(frac * self.width)
        el = now - self._t_origin
        eta = self.eta(k, now)
        eta_s = f"{eta:6.1f}s" if eta is not None else "    --"
        return (f"{self.label} [{'#' * fill}{'.' * (self.width - fill)}] "
                f"{100 * frac:5.1f}%  {el:6.1f}s elapsed, ETA {eta_s}")

    def update(self, k: int) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if not self._started:           # the first update is the rate's reference
            self._t0, self._k0, self._started = now, int(k), True
        if now - self._last < 0.1 and k < self.total:
            return
        self._last = now
        self.stream.write("\r" + self.line(k, now))
        self.stream.flush()
        self._drawn = True

    def close(self) -> None:
        if self.enabled and self._drawn:
            self.stream.write("\n")
            self.stream.flush()
