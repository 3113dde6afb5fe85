"""Layer 1: robot models.

Table 2 as data (:data:`TABLE2`), the yourdfpy URDF generator, Pinocchio arm and
formation models, the paper's closed-form 2-link model (eq. 64) and the validation
behind ``mmctl validate`` (Table 2 against eq. 64; any arm's rigid-body identities; any
arm against a lab's own closed form, ``--model``). Every rigid-body quantity (M, M^-1, C, G, ABA) comes from
Pinocchio; :class:`ClosedFormTwoLink` is only a check.
"""
from __future__ import annotations

from .._lazy import lazy_exports

#: public name -> the submodule that defines it (imported on first use: ``import
#: mmctl.models.table2`` does not load Pinocchio, yourdfpy or trimesh)
_WHERE = {
    "TABLE2": "table2", "TABLE2_NAMES": "table2", "ArmParams": "table2",
    "get_params": "table2",
    "rod_inertia": "urdf", "table2_robot": "urdf", "table2_urdf": "urdf",
    "table2_urdf_string": "urdf", "write_table2_urdfs": "urdf",
    "EXAMPLE_ROBOTS": "robot", "STANDARD_GRAVITY": "robot", "TABLE2_GRAVITY": "robot",
    "URDF_GRAVITY": "robot", "ArmModel": "robot", "ModelWarning": "robot",
    "default_locked_joints": "robot", "example_robot_data_dir": "robot",
    "example_robot_names": "robot", "known_robot_names": "robot", "load_arm": "robot",
    "GRAVITY_MODES": "formation", "Formation": "formation",
    "split_inverse_mass": "formation",
    "ArmBatch": "batch",
    "ClosedFormTwoLink": "closed_form",
    "ClosedFormReport": "validate", "ValidationReport": "validate",
    "load_params_file": "validate", "validate_closed_form": "validate",
    "validate_table2": "validate",
    "IDENTITIES": "identities", "IdentityReport": "identities",
    "check_identities": "identities",
    "UserModelReport": "user_model", "load_user_model": "user_model",
    "validate_user_model": "user_model",
}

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


__getattr__, __dir__ = lazy_exports(__name__, _WHERE)
