"""mmctl: model-driven, fault-tolerant cooperative control of multiple robot arms.

Implements Zhang, Yang, Liu, Huang, "Optimal Sliding Mode Fault-Tolerant Control for
Multiple Robotic Manipulators via Critic-Only Dynamic Programming", Sensors 2025,
25(17), 5410, on top of Pinocchio. See docs/architecture.md for the layers.
"""
__version__ = "0.1.0"

__all__ = ["Controller", "ControllerState", "load_scenario", "simulate", "load_result",
           "__version__"]


def __getattr__(name):
    """The public entry points, imported on first use (``import mmctl`` stays light)::

        from mmctl import Controller, load_scenario, simulate, load_result
    """
    if name in ("Controller", "ControllerState"):
        from .sim import io_controller
        return getattr(io_controller, name)
    if name == "load_scenario":
        from .sim.scenario import load_scenario
        return load_scenario
    if name == "simulate":
        from .sim.engine import simulate
        return simulate
    if name == "load_result":
        from .sim.results import load_result
        return load_result
    raise AttributeError(f"module 'mmctl' has no attribute {name!r}")
