"""Actuator fault model (paper eq. 4).

The torque that reaches joint (i, s) is (docs/equations.md §1)::

    τ_{i,s} = Φ_{i,s} τh_{i,s} + δ_{i,s}                                   (4)

with τh the commanded torque (in the full controller: τγ of eq. 39, see eq. 40),
Φ ∈ (0, 1] the remaining effectiveness (loss-of-effectiveness / "bias" fault) and δ
an additive fault. Here ``δ(t) = delta_bias + delta_amp sin(delta_omega t)`` (Table 3:
0.05 + 0.05 sin 0.8 t, t the absolute simulation time), active from ``onset`` on, on
the selected arms × joints; healthy entries and times before the onset get τ = τh.

Ambiguity A-1 (see docs/notes/multiagent_qppc_faults.md): Table 3's Φ = 0.01 is kept as
a plain number meaning *remaining* effectiveness (the ``'literal'`` reading: 1 % of the
torque is left). The other reading, "a 1 % loss", is simply Φ = 0.99;
:meth:`FaultParams.table3` builds either. The onset time is not in the paper; the
default here is 0 (faulty from the start) and scenarios set it.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from .._jit import flat
from .._kdata import KernelData, ipack, pack
from .._params import Params, Selection, between, nonnegative, param
from ..errors import ParameterError
from . import kernels as _k

__all__ = ["FaultParams", "ActuatorFault", "NoFault", "PHI_READINGS", "faults_kernel_data"]

#: A-1 readings of Table 3's "Φ = 0.01": remaining effectiveness 0.01, or a 1 % loss
PHI_READINGS = {"literal": 0.01, "loss": 0.99}


def _selection(name: str, value: Any) -> tuple | None:
    """Normalise an arms/joints selection: None, 0-based index list or boolean mask."""
    if value is None:
        return None
    try:
        arr = np.asarray(value)
    except Exception as exc:  # pragma: no cover - defensive
        raise ParameterError(f"FaultParams.{name} must be None, an index list or a mask") from exc
    if arr.ndim != 1:
        raise ParameterError(f"FaultParams.{name} must be None, a 1-D index list or a 1-D boolean "
                             f"mask, got {value!r}")
    if arr.dtype == bool:
        return tuple(bool(x) for x in arr)
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        raise ParameterError(f"FaultParams.{name} indices must be integers, got {value!r}")
    if np.any(arr < 0):
        raise ParameterError(f"FaultParams.{name} indices must be >= 0 (0-based), got {value!r}")
    return tuple(int(x) for x in arr)


@dataclass(frozen=True)
class FaultParams(Params):
    """Parameters of eq. 4 (defaults: Table 3, literal reading of A-1, onset 0).

    Phi        remaining effectiveness, in (0, 1] (1 = healthy gain)
    delta_bias, delta_amp, delta_omega   δ(t) = bias + amp sin(omega t) (Table 3: 0.05, 0.05, 0.8)
    onset      time (s, >= 0) from which the fault acts; τ = τh before
    arms, joints   None (all), a 0-based index list, or a boolean mask; the faulty set is
               the product arms × joints (a scenario's ``[[faults]]`` writes "all" or
               1-based numbers)
    """

    Phi: float = param(0.01, check=between(0.0, 1.0, lo_open=True),
                       doc="Φ: the remaining effectiveness (eq. 4; A-1: Table 3's 0.01 read "
                           "literally)")
    delta_bias: float = param(0.05, unit="N·m", doc="δ's constant part (eq. 4, Table 3)")
    delta_amp: float = param(0.05, unit="N·m", doc="δ's amplitude (eq. 4, Table 3)")
    delta_omega: float = param(0.8, unit="rad/s", doc="δ's angular frequency (eq. 4, Table 3)")
    onset: float = param(0.0, check=nonnegative, unit="s",
                         doc="the time the fault starts (τ = τh before)")
    arms: Sequence[int] | Sequence[bool] | None = param(
        None, check=Selection("arm", base=0, none_ok=True, mask_ok=True),
        doc="the faulty arms (the faulty set is arms × joints)")
    joints: Sequence[int] | Sequence[bool] | None = param(
        None, check=Selection("joint", base=0, none_ok=True, mask_ok=True),
        doc="the faulty joints of those arms")

    def __post_init__(self) -> None:
        object.__setattr__(self, "arms", _selection("arms", self.arms))
        object.__setattr__(self, "joints", _selection("joints", self.joints))
        super().__post_init__()

    @classmethod
    def table3(cls, reading: str = "literal", **overrides: Any) -> "FaultParams":
        """Table 3's fault, Φ per A-1 ``reading``: ``'literal'`` (Φ = 0.01 remains) or
        ``'loss'`` (a 1 % loss, Φ = 0.99); other fields can be overridden."""
        if reading not in PHI_READINGS:
            raise ParameterError(f"FaultParams.table3 reading must be one of "
                                 f"{', '.join(map(repr, PHI_READINGS))}, got {reading!r}")
        return cls(**{"Phi": PHI_READINGS[reading], **overrides})


def _mask_1d(sel: tuple | None, size: int, name: str) -> np.ndarray:
    if sel is None:
        return np.ones(size, dtype=bool)
    if sel and isinstance(sel[0], bool):
        if len(sel) != size:
            raise ParameterError(f"FaultParams.{name} mask has length {len(sel)}, expected {size}")
        return np.array(sel, dtype=bool)
    m = np.zeros(size, dtype=bool)
    for k in sel:
        if k >= size:
            raise ParameterError(f"FaultParams.{name} index {k} outside 0..{size - 1}")
        m[k] = True
    return m


class ActuatorFault:
    """Eq. 4 applied to a commanded torque array of shape (n, N).

    ``shape`` fixes (n, N) and validates the arms/joints selection at construction;
    if omitted, it is taken from the first ``apply`` call.
    """

    def __init__(self, params: FaultParams, shape: tuple[int, int] | None = None):
        if not isinstance(params, FaultParams):
            raise ParameterError(f"ActuatorFault.params must be FaultParams, got {params!r}")
        self.params = params
        self.shape: tuple[int, int] | None = None
        self.mask: np.ndarray | None = None
        if shape is not None:
            self._set_shape(tuple(shape))

    def _set_shape(self, shape: tuple[int, ...]) -> None:
        if len(shape) != 2 or min(shape) < 1:
            raise ParameterError(f"ActuatorFault.shape must be (n, N) with n, N >= 1, got {shape!r}")
        p = self.params
        m = _mask_1d(p.arms, shape[0], "arms")[:, None] & _mask_1d(p.joints, shape[1], "joints")[None, :]
        m.setflags(write=False)
        self.shape, self.mask = (int(shape[0]), int(shape[1])), m
        self._mask_f = m.astype(np.float64).reshape(-1)         # the kernel's mask

    def _ensure(self, shape: tuple[int, ...]) -> None:
        if self.shape is None:
            self._set_shape(shape)
        elif tuple(shape) != self.shape:
            raise ParameterError(f"ActuatorFault: torque shape {tuple(shape)} != {self.shape}")

    def active(self, t: float) -> bool:
        """True once t >= onset."""
        return t >= self.params.onset

    def delta(self, t: float) -> float:
        """Additive fault value δ(t) = bias + amp sin(omega t) (applied only when active)."""
        p = self.params
        return _k.fault_delta(float(t), float(p.delta_bias), float(p.delta_amp),
                              float(p.delta_omega))

    def effectiveness(self, t: float) -> np.ndarray:
        """Φ(t) per entry, (n, N): Phi on faulty entries after the onset, 1 elsewhere."""
        self._require_shape()
        return np.where(self.mask & self.active(t), self.params.Phi, 1.0)

    def additive(self, t: float) -> np.ndarray:
        """δ(t) per entry, (n, N): δ(t) on faulty entries after the onset, 0 elsewhere."""
        self._require_shape()
        return np.where(self.mask & self.active(t), self.delta(t), 0.0)

    def _require_shape(self) -> None:
        if self.shape is None:
            raise ParameterError("ActuatorFault: shape unknown; pass shape= or call apply() first")

    def apply(self, tau_cmd: np.ndarray, t: float) -> np.ndarray:
        """Torque reaching the joints, eq. 4: Φ τ_cmd + δ on faulty entries after the
        onset, τ_cmd elsewhere (a new array)."""
        tau_cmd = np.asarray(tau_cmd, dtype=float)
        self._ensure(tau_cmd.shape)
        out = np.empty(self.shape)
        self._apply_flat(float(t), flat(tau_cmd, self.shape), out.reshape(-1))
        return out

    def _apply_flat(self, t: float, tau: np.ndarray, out: np.ndarray) -> None:
        """:func:`mmctl.control.kernels.fault_apply` on flat (n*N,) arrays."""
        p = self.params
        _k.fault_apply(t, float(p.Phi), float(p.delta_bias), float(p.delta_amp),
                       float(p.delta_omega), float(p.onset), self._mask_f, tau, out)

    def kernel_data(self, n: int | None = None, N: int | None = None,
                    dt: float | None = None) -> KernelData:
        """Kernel data: ``[Phi, bias, amp, omega, onset, mask (n*N)]`` (``FT_*``)."""
        if n is not None:
            self._ensure((int(n), int(N)))
        self._require_shape()
        p = self.params
        return KernelData(prm=pack(p.Phi, p.delta_bias, p.delta_amp, p.delta_omega, p.onset,
                                   self._mask_f))

    def __repr__(self) -> str:
        return f"ActuatorFault({self.params!r}, shape={self.shape})"


class NoFault:
    """Healthy actuators: τ = τ_cmd (the default when a scenario has no fault)."""

    params = None

    def __init__(self, params: Any = None, shape: tuple[int, int] | None = None):
        self.shape = None if shape is None else (int(shape[0]), int(shape[1]))

    def active(self, t: float) -> bool:
        return False

    def delta(self, t: float) -> float:
        return 0.0

    def effectiveness(self, t: float) -> np.ndarray:
        if self.shape is None:
            raise ParameterError("NoFault: shape unknown; pass shape= or call apply() first")
        return np.ones(self.shape)

    def additive(self, t: float) -> np.ndarray:
        if self.shape is None:
            raise ParameterError("NoFault: shape unknown; pass shape= or call apply() first")
        return np.zeros(self.shape)

    def apply(self, tau_cmd: np.ndarray, t: float) -> np.ndarray:
        tau_cmd = np.asarray(tau_cmd, dtype=float)
        if self.shape is None and tau_cmd.ndim == 2:
            self.shape = tau_cmd.shape
        return tau_cmd.copy()

    def __repr__(self) -> str:
        return "NoFault()"



def faults_kernel_data(faults, n: int, N: int) -> KernelData:
    """The kernel data of a list of faults applied in turn (eq. 4 each;
    :func:`mmctl.control.step_kernels.faults_calc`): ``[count]`` and the faults' segments
    (a :class:`NoFault` is the identity and adds none)."""
    segs = [f.kernel_data(n, N) for f in faults if not isinstance(f, NoFault)]
    return KernelData(prm=pack(*[k.prm for k in segs]) if segs else np.zeros(0),
                      iprm=ipack(len(segs)))
