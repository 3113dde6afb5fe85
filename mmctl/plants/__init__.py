"""Layer between control and sim: the plants a controller outside the simulator drives.

:class:`Plant` (the protocol, :mod:`mmctl.plants.base`), :class:`PinocchioPlant`
(mmctl's own integration), :class:`MujocoPlant` (``pip install 'mmctl[mujoco]'``) and
:class:`DrakePlant` (``pip install 'mmctl[drake]'``). The simulator packages are
imported only when a MujocoPlant / DrakePlant is built. See docs/plants.md.
"""
from .base import INTEGRATORS, MissingExtraError, Plant
from .drake_plant import DrakePlant
from .mujoco_plant import MujocoPlant
from .pinocchio_plant import PinocchioPlant
from .urdf_prep import DYNAMICS, simulator_urdf

__all__ = ["Plant", "PinocchioPlant", "MujocoPlant", "DrakePlant", "MissingExtraError",
           "INTEGRATORS", "DYNAMICS", "simulator_urdf"]
