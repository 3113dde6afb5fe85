"""The ``[network]`` and ``[sensors]`` sections (issue 20: imperfect networks and sensors).

Both are optional: a scenario without them runs the paper's ideal loop (every
neighbour's state at once, always, at the control rate; exact q, q̇), bit for bit as
before. The model and its equations: ``docs/networks.md``; the kernels:
:mod:`mmctl.sim.network_kernels`; the engine's arrays: :mod:`mmctl.sim.network`.

``[network]`` (applied to every message of the graph, the observers' neighbour terms,
and to the leader's signal q_L, v_0 to each pinned follower: the leader edges 0 -> i)::

    delay = 0.01          # s, every edge (a constant ...)
    jitter = 0.002        # s, ... plus U(0, jitter) per message
    period = 0.01         # s, messages every T_c (a multiple of dt); held by the receiver
    loss = 0.05           # Bernoulli rate (gilbert_elliott: the loss rate in the good state)
    loss_model = "bernoulli"   # | "gilbert_elliott" (bursts: p_gb good->bad, p_bg bad->good)
    p_gb = 0.01
    p_bg = 0.25
    seed = 0
    leader_prediction = false     # true: the pinned receiver predicts q_L, v_0 over the
                                  # held sample's age with the leader's model (Table 3)
    neighbour_prediction = false  # true: q̂_j + v_j * age (first-order hold), v_j held
    [[network.edge]]      # per-edge overrides of delay / loss (from = 0: the leader)
    from = 1
    to = 2
    delay = 0.05

``[sensors]``::

    counts_per_rev = 131072        # encoder resolution: q quantised to 2π / counts
    q_noise = 0.0                  # rad, std of the additive noise on q (before quantising)
    dq_noise = 0.0                 # rad/s, std of the additive noise on q̇ (measured only)
    velocity = "measured"          # | "differentiated": filtered finite difference of q
                                   # | "observer": a second-order kinematic observer of q
    velocity_cutoff = 50.0         # Hz, the differentiated q̇'s first-order low-pass, or
                                   #   the observer's (critically damped) double pole
    seed = 0
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..errors import ScenarioError
from . import schema as sc
from .schema import Bad, toml_repr

__all__ = ["NetworkConfig", "SensorsConfig", "EdgeOverride", "NETWORK_KEYS", "SENSORS_KEYS",
           "LOSS_MODELS", "VELOCITY_MODES", "check_network_cross"]

LOSS_MODELS = ("bernoulli", "gilbert_elliott")
VELOCITY_MODES = ("measured", "differentiated", "observer")

_NONNEG = sc.Number(lo=0.0)
_RATE = sc.Number(lo=0.0, hi=1.0)


@dataclass(frozen=True)
class EdgeOverride:
    """One ``[[network.edge]]`` row: the edge ``src -> dst`` (1-based followers, as in
    ``[graph] edges``; ``src = 0``: the leader's edge to the pinned follower ``dst``),
    its own delay (s) and / or loss rate (None: the section's)."""
    src: int
    dst: int
    delay: float | None = None
    loss: float | None = None


class _EdgeRows:
    """``[[network.edge]]``: a list of tables with ``from``, ``to`` (required) and
    ``delay``, ``loss`` (optional); one row per edge."""
    _ROW = {"from": sc.Integer(lo=0, what="a follower number (an integer >= 1) or 0 (the "
                                          "leader)"),
            "to": sc.Integer(lo=1, what="a follower number (an integer >= 1)"),
            "delay": _NONNEG, "loss": _RATE}

    def describe(self) -> str:
        return "[[network.edge]] tables (from, to, delay, loss)"

    def __call__(self, v: Any) -> tuple:
        if isinstance(v, dict):
            v = [v]
        if not isinstance(v, list):
            raise Bad(f"must be {self.describe()}")
        out, seen = [], {}
        for k, row in enumerate(v, start=1):
            if not isinstance(row, dict):
                raise Bad("must be a table (from = .., to = .., delay = .., loss = ..)",
                          index=k, value=row)
            for key, x in row.items():
                if key not in self._ROW:
                    raise Bad(f"unknown key {key!r} (known: {', '.join(self._ROW)})",
                              index=k, value=row)
                try:
                    self._ROW[key](x)
                except Bad as exc:
                    raise Bad(f"{key} = {toml_repr(x)}: {exc.problem}", index=k,
                              value=row) from None
            for key in ("from", "to"):
                if key not in row:
                    raise Bad(f"needs {key} (the edge's follower numbers; from = 0: the "
                          f"leader)", index=k, value=row)
            pair = (int(row["from"]), int(row["to"]))
            if pair in seen:
                raise Bad(f"the same edge as edge[{seen[pair]}]", index=k, value=row)
            seen[pair] = k
            out.append(EdgeOverride(pair[0], pair[1],
                                    None if "delay" not in row else float(row["delay"]),
                                    None if "loss" not in row else float(row["loss"])))
        return tuple(out)


#: the key tables (the loader, mmctl.sim.scenario, checks each key with these)
NETWORK_KEYS = {"delay": _NONNEG, "jitter": _NONNEG, "period": sc.Number(lo=0.0, lo_open=True),
                "loss": _RATE, "loss_model": sc.Choice(LOSS_MODELS), "p_gb": _RATE,
                "p_bg": _RATE, "seed": sc.Integer(lo=0), "leader_prediction": sc.Bool(),
                "neighbour_prediction": sc.Bool(), "edge": _EdgeRows()}
SENSORS_KEYS = {"counts_per_rev": sc.Integer(lo=1),
                "q_noise": _NONNEG, "dq_noise": _NONNEG,
                "velocity": sc.Choice(VELOCITY_MODES),
                "velocity_cutoff": sc.Number(lo=0.0, lo_open=True),
                "seed": sc.Integer(lo=0)}


@dataclass(frozen=True)
class NetworkConfig:
    """[network]: the message model of every edge, the graph's and the leader's (module
    docstring). ``period`` None: a message every control step. ``leader_prediction``:
    the pinned receivers evaluate the leader's model (Table 3) forward from the held,
    time-stamped q_L, v_0 to their own time; ``neighbour_prediction``: the receivers use
    q̂_j + v_j * age for the held q̂_j (a first-order hold; v_j held as it is)."""
    delay: float = 0.0
    jitter: float = 0.0
    period: float | None = None
    loss: float = 0.0
    loss_model: str = "bernoulli"
    p_gb: float = 0.0
    p_bg: float = 1.0
    seed: int = 0
    leader_prediction: bool = False
    neighbour_prediction: bool = False
    edge: tuple[EdgeOverride, ...] = ()

    def __post_init__(self):
        if self.loss_model == "bernoulli":
            for key, default in (("p_gb", 0.0), ("p_bg", 1.0)):
                if getattr(self, key) != default:
                    raise ScenarioError(f"[network] {key} = {toml_repr(getattr(self, key))}: "
                                        f"acts only with loss_model = \"gilbert_elliott\"")
        elif self.p_bg == 0.0 and self.p_gb > 0.0:
            raise ScenarioError("[network] p_bg = 0.0: a burst would never end (with "
                                "p_gb > 0); give the bad->good probability in (0, 1]")


@dataclass(frozen=True)
class SensorsConfig:
    """[sensors]: what the controller measures (module docstring). ``counts_per_rev``
    None: no quantisation; ``velocity_cutoff`` in Hz (needed when differentiated)."""
    counts_per_rev: int | None = None
    q_noise: float = 0.0
    dq_noise: float = 0.0
    velocity: str = "measured"
    velocity_cutoff: float | None = None
    seed: int = 0

    def __post_init__(self):
        if self.velocity != "measured":
            if self.velocity_cutoff is None:
                raise ScenarioError(f"[sensors] velocity = \"{self.velocity}\": needs "
                                    f"velocity_cutoff (Hz, the bandwidth of the q̇ "
                                    f"estimated from the measured q)")
            if self.dq_noise != 0.0:
                raise ScenarioError(f"[sensors] dq_noise = {toml_repr(self.dq_noise)}: no "
                                    f"effect with velocity = \"{self.velocity}\" (q̇ is "
                                    f"estimated from the measured q; use q_noise)")
        elif self.velocity_cutoff is not None:
            raise ScenarioError(f"[sensors] velocity_cutoff = {toml_repr(self.velocity_cutoff)}"
                                f": acts only with velocity = \"differentiated\" or "
                                f"\"observer\"")


def period_steps(period: float | None, dt: float) -> int:
    """T_c / dt as a whole number of steps (None: 1); raises ValueError if T_c is not a
    multiple of dt."""
    if period is None:
        return 1
    p = int(round(period / dt))
    if p < 1 or abs(period - p * dt) > 1e-9 * max(period, dt):
        raise ValueError(p)
    return p


def check_network_cross(s) -> None:
    """What spans sections: the period against [simulation] dt, the edge rows against
    [graph] edges (``from = 0``: against [graph] pinned), the observer's law (messages
    carry q̂, v: the resolved ḣ only)."""
    net = s.network
    if net is None:
        return
    dt = float(s.simulation.dt)
    try:
        period_steps(net.period, dt)
    except ValueError:
        raise ScenarioError(f"[network] period = {toml_repr(net.period)}: must be a whole "
                            f"multiple of [simulation] dt = {dt:g} s") from None
    edges = {(int(a), int(b)) for a, b in s.graph.edges}
    pinned = sorted(int(i) for i in s.graph.pinned)
    for k, e in enumerate(net.edge, start=1):
        row = {"from": e.src, "to": e.dst}
        if e.src == 0:
            if e.dst not in pinned:
                raise ScenarioError(f"[network] edge[{k}] = {toml_repr(row)}: follower "
                                    f"{e.dst} is not pinned, the leader sends to "
                                    f"{', '.join(map(str, pinned)) or 'none'} ([graph] "
                                    f"pinned)")
        elif (e.src, e.dst) not in edges:
            raise ScenarioError(f"[network] edge[{k}] = {toml_repr(row)}: the graph has no "
                                f"edge {e.src} -> {e.dst} ([graph] edges)")
    if s.observer.h_law != "closed":
        raise ScenarioError(f"[network]: needs [observer] h_law = \"closed\" (messages carry "
                            f"q̂, v; the coupled ḣ law needs every neighbour's h at once), "
                            f"got {s.observer.h_law!r}")
