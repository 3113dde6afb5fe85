"""Layer 1: robot models.

Table 2 as data (:data:`TABLE2`), the yourdfpy URDF generator, Pinocchio arm and
formation models, the paper's closed-form 2-link model (eq. 64) and the validation
behind ``mmctl validate`` (Table 2 against eq. 64; any arm's rigid-body identities; any
arm against a lab's own closed form, ``--model``). Every rigid-body quantity (M, M^-1, C, G, ABA) comes from
Pinocchio; :class:`ClosedFormTwoLink` is only a check.
"""
from .table2 import TABLE2, TABLE2_NAMES, ArmParams, get_params
from .urdf import (rod_inertia, table2_robot, table2_urdf, table2_urdf_string,
                   write_table2_urdfs)
from .robot import (EXAMPLE_ROBOTS, STANDARD_GRAVITY, TABLE2_GRAVITY, URDF_GRAVITY, ArmModel,
                    ModelWarning, default_locked_joints, example_robot_data_dir,
                    example_robot_names, known_robot_names, load_arm)
from .formation import GRAVITY_MODES, Formation, split_inverse_mass
from .batch import ArmBatch
from .closed_form import ClosedFormTwoLink
from .validate import (ClosedFormReport, ValidationReport, load_params_file,
                       validate_closed_form, validate_table2)
from .identities import IDENTITIES, IdentityReport, check_identities
from .user_model import UserModelReport, load_user_model, validate_user_model

__all__ = [
    "TABLE2", "TABLE2_NAMES", "ArmParams", "get_params",
    "rod_inertia", "table2_robot", "table2_urdf", "table2_urdf_string", "write_table2_urdfs",
    "EXAMPLE_ROBOTS", "STANDARD_GRAVITY", "TABLE2_GRAVITY", "URDF_GRAVITY", "ArmModel",
    "ModelWarning", "default_locked_joints",
    "example_robot_data_dir", "example_robot_names", "known_robot_names", "load_arm",
    "GRAVITY_MODES", "Formation", "ArmBatch", "split_inverse_mass",
    "ClosedFormTwoLink",
    "ValidationReport", "validate_table2", "ClosedFormReport", "load_params_file",
    "validate_closed_form", "IDENTITIES", "IdentityReport", "check_identities",
    "UserModelReport", "load_user_model", "validate_user_model",
]
