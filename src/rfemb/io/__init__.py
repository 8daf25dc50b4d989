"""The file layer: model files (TOML) and their schema, URDF robots, MuJoCo MJCF export,
Pinocchio models, result files (CSV, NPZ, HDF5), robot logs and atomic writes.
"""

from typing import TYPE_CHECKING

from rfemb._lazy import lazy_exports

if TYPE_CHECKING:  # imported on first use (rfemb._lazy): a command loads only the modules it needs
    from rfemb.io._files import atomic_path as atomic_path
    from rfemb.io._files import atomic_write as atomic_write
    from rfemb.io._mjcf import exported_model as exported_model
    from rfemb.io._mjcf import to_mjcf as to_mjcf
    from rfemb.io._mjcf import write_mjcf as write_mjcf
    from rfemb.io._modelfile import load_scenario as load_scenario
    from rfemb.io._modelfile import shipped_models as shipped_models
    from rfemb.io._pinocchio import to_pinocchio as to_pinocchio
    from rfemb.io._results import StoredResult as StoredResult
    from rfemb.io._results import load_result as load_result
    from rfemb.io._results import save_result as save_result
    from rfemb.io._robotlog import RobotLog as RobotLog
    from rfemb.io._robotlog import log_drives as log_drives
    from rfemb.io._robotlog import read_robot_log as read_robot_log
    from rfemb.io._robotlog import write_robot_log as write_robot_log
    from rfemb.io._urdf import LinkPlacement as LinkPlacement
    from rfemb.io._urdf import UrdfRobot as UrdfRobot
    from rfemb.io._urdf import add_urdf as add_urdf
    from rfemb.io._urdf import shipped_robot as shipped_robot

__all__ = [
    "load_scenario",
    "shipped_models",
    "UrdfRobot",
    "LinkPlacement",
    "add_urdf",
    "shipped_robot",
    "to_mjcf",
    "write_mjcf",
    "exported_model",
    "to_pinocchio",
    "StoredResult",
    "save_result",
    "load_result",
    "RobotLog",
    "read_robot_log",
    "write_robot_log",
    "log_drives",
    "atomic_path",
    "atomic_write",
]

__getattr__, __dir__ = lazy_exports(__name__, __file__)
