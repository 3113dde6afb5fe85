"""A scenario's plant as a :class:`mmctl.plants.Plant`: the same arms, base poses,
gravity mode, dt, faults and disturbance the engine would integrate
(:class:`mmctl.sim.engine.System` builds them), for a controller run outside the
engine on PinocchioPlant, MujocoPlant or DrakePlant.

``[plant] mass_error`` (with its ``seed``) reaches MuJoCo / Drake as their
``mass_error`` option: the URDF inertials perturbed by the law of
:mod:`mmctl.sim.plant`, per URDF link (docs/plants.md); mmctl's friction law
(``viscous``, ``coulomb``) has no counterpart there and is refused.
"""
from __future__ import annotations

from ..errors import ParameterError
from ..plants import DrakePlant, MujocoPlant, PinocchioPlant

__all__ = ["make_plant", "PLANT_KINDS"]

PLANT_KINDS = {"pinocchio": PinocchioPlant, "mujoco": MujocoPlant, "drake": DrakePlant}


def make_plant(scenario, kind: str = "pinocchio", *, system=None, **options):
    """The plant of ``scenario`` (a :class:`~mmctl.sim.scenario.Scenario`) in ``kind``
    (``"pinocchio" | "mujoco" | "drake"``); ``system``: a built System to reuse;
    ``options``: extra keyword arguments of the plant (``dynamics="urdf"``...)."""
    from .system import System
    if kind not in PLANT_KINDS:
        raise ParameterError(f"plant kind must be one of {', '.join(PLANT_KINDS)}, "
                             f"got {kind!r}")
    sysm = system or System(scenario)
    cfg = sysm.plant_config
    if cfg.viscous > 0.0 or cfg.coulomb > 0.0:
        raise ParameterError("[plant] viscous / coulomb (mmctl's friction law) is not "
                             "available on an outside plant: set them to 0")
    if cfg.mass_error > 0.0:
        if kind == "pinocchio":
            raise ParameterError("[plant] mass_error: mmctl's own perturbed plant runs "
                                 "inside simulate(); PinocchioPlant integrates the nominal "
                                 "model (use kind mujoco or drake, or simulate)")
        options.setdefault("mass_error", cfg.mass_error)
        options.setdefault("seed", cfg.seed)
    dyn = sysm.dynamics
    s = sysm.scenario
    integrator = options.pop("integrator", s.simulation.integrator)
    kw = dict(gravity=s.formation.gravity, dt=s.simulation.dt, faults=sysm.faults,
              disturbance=sysm.disturbance, integrator=integrator,
              world_gravity=getattr(dyn, "world_gravity", None))
    if s.formation.gravity == "paper":
        kw["paper_gravity"] = dyn.paper_gravity
    return PLANT_KINDS[kind](dyn.arms, dyn.base_poses, **kw, **options)
