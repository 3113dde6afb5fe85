"""Where the robot files come from: example-robot-data's fixed-base arms, resolved
through the installed distribution (the 6.x wheel ships the files under
``cmeel.prefix/share/example-robot-data/robots`` and no Python loader), and the names
:func:`mmctl.models.robot.load_arm` accepts."""
from __future__ import annotations

import functools
import importlib.metadata
from pathlib import Path

from ..errors import ModelError
from .table2 import TABLE2_NAMES

__all__ = ["EXAMPLE_ROBOTS", "example_robot_data_dir", "example_robot_names",
           "known_robot_names"]

#: example-robot-data fixed-base arms: name -> path under ``robots/``
EXAMPLE_ROBOTS: dict[str, str] = {
    "double_pendulum": "double_pendulum_description/urdf/double_pendulum.urdf",
    "double_pendulum_continuous": "double_pendulum_description/urdf/double_pendulum_continuous.urdf",
    "double_pendulum_simple": "double_pendulum_description/urdf/double_pendulum_simple.urdf",
    "asr_twodof": "asr_twodof_description/urdf/TwoDofs.urdf",
    "ur3": "ur_description/urdf/ur3_robot.urdf",
    "ur3_gripper": "ur_description/urdf/ur3_gripper.urdf",
    "ur3_limited": "ur_description/urdf/ur3_joint_limited_robot.urdf",
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "ur5_gripper": "ur_description/urdf/ur5_gripper.urdf",
    "ur5_limited": "ur_description/urdf/ur5_joint_limited_robot.urdf",
    "ur10": "ur_description/urdf/ur10_robot.urdf",
    "ur10_limited": "ur_description/urdf/ur10_joint_limited_robot.urdf",
    "panda": "panda_description/urdf/panda.urdf",
    "kinova": "kinova_description/robots/kinova.urdf",
    "xarm7": "xarm_description/urdf/xarm7.urdf",
    "z1": "z1_description/urdf/z1.urdf",
    "so100": "so_arm_description/urdf/so100.urdf",
    "so101": "so_arm_description/urdf/so101.urdf",
}


# ----------------------------------------------------------------------------------
# example-robot-data lookup
# ----------------------------------------------------------------------------------
@functools.lru_cache(maxsize=1)
def example_robot_data_dir() -> Path:
    """``.../share`` folder holding ``example-robot-data/robots`` (the package dir).

    Located through the installed distribution's file list (the wheel has no Python
    module). Raises :class:`ModelError` if example-robot-data is not installed.
    """
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise ModelError("example-robot-data is not installed "
                         "(pip install example-robot-data)") from None
    for f in dist.files or ():
        parts = Path(str(f)).parts
        for k in range(len(parts) - 2):
            if parts[k] == "share" and parts[k + 1] == "example-robot-data" \
                    and parts[k + 2] == "robots":
                share = Path(dist.locate_file(Path(*parts[:k + 1])))
                if (share / "example-robot-data" / "robots").is_dir():
                    return share.resolve()
    raise ModelError("example-robot-data is installed but its "
                     "share/example-robot-data/robots folder was not found")


def example_robot_names() -> tuple[str, ...]:
    """Names :meth:`ArmModel.from_example_robot_data` accepts."""
    return tuple(EXAMPLE_ROBOTS)


def known_robot_names() -> tuple[str, ...]:
    """Every robot name :func:`load_arm` accepts (Table 2, then example-robot-data)."""
    return TABLE2_NAMES + example_robot_names()
