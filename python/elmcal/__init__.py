"""elmcal: absolute calibration of industrial robot arms.

The C++ core (``elmcal._core``, seen through ``elmcal.core``) holds the robot
model, the Comau conventions, the IK solvers, the ELM, the calibration model and
the compensation engine; this package re-exports its public face and adds the
data, the services a script calls (``calibration``, ``workflow``), the CLI and
NumPy conveniences. Units: SI (m, rad) in the API, mm and degrees in files,
CLI and reports.
"""
from __future__ import annotations

import os

from elmcal.core import (
    CalibrateOptions,
    Calibration,
    CompensatorOptions,
    Compensator,
    CompStatus,
    DomainPolicy,
    ElmOptions,
    AnalyticIK,
    Error,
    GeometricPerturbation,
    IkSolution,
    IkStatus,
    InputError,
    JointPerturbation,
    JointType,
    KinematicsError,
    NumericIK,
    NumericIkResult,
    Reachability,
    RobotModel,
    Segment,
    UrdfError,
    check_reachability,
    rpy_to_matrix,
)
from elmcal.control import comau

from elmcal.core import __version__  # the VERSION file, through the C++ core

__all__ = [
    "CalibrateOptions", "Calibration", "CompensatorOptions", "Compensator", "CompStatus", "DomainPolicy",
    "ELMClassifier", "ELMRegressor", "ElmOptions", "__version__",
    "AnalyticIK", "Error", "GeometricPerturbation", "IkSolution", "IkStatus", "InputError",
    "JointPerturbation", "JointType", "KinematicsError", "NumericIK", "NumericIkResult",
    "Reachability", "RobotModel", "Segment", "UrdfError", "check_reachability", "comau",
    "RobotChoice", "load_robot", "preset_names", "preset_path", "robot_urdf_path", "rpy_to_matrix",
]


#: The shipped robot URDFs (package data; a folder beside this file: no importlib.resources, 50 ms at start).
_ROBOTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "robots")


def __getattr__(name):
    """The ELM estimators load on first use: they import scikit-learn (1-4 s), which no command needs
    until it makes one (PEP 562)."""
    if name in ("ELMClassifier", "ELMRegressor"):
        from elmcal.calibration import elm

        return getattr(elm, name)
    raise AttributeError(f"module 'elmcal' has no attribute '{name}'")


def preset_names() -> list[str]:
    """Names of the robot URDFs shipped as package data (e.g. ``"ns12-185"``)."""
    return sorted(n[:-5] for n in os.listdir(_ROBOTS) if n.endswith(".urdf"))


def preset_path(name: str) -> str:
    """File path of a shipped robot URDF. Raises InputError for an unknown name."""
    if name not in preset_names():
        raise InputError(f"unknown robot preset '{name}' (known: {', '.join(preset_names())})")
    return os.path.join(_ROBOTS, f"{name}.urdf")


class RobotChoice(str):
    """A robot as a command line names it: the preset name or URDF path (the string itself), and the
    chain's base and tip links when the URDF is a tree (``--base-link``, ``--tip-link``; "" for the
    root and the single leaf). load_robot reads the links from it."""

    def __new__(cls, robot: str, base_link: str = "", tip_link: str = ""):
        self = super().__new__(cls, robot)
        self.base_link, self.tip_link = base_link or "", tip_link or ""
        return self


def robot_urdf_path(robot: str) -> str:
    """The URDF file of a preset name or a URDF path. Raises InputError when it is neither."""
    if robot in preset_names():
        return preset_path(robot)
    if os.path.sep in robot or robot.endswith(".urdf") or os.path.exists(robot):
        return robot
    raise InputError(
        f"robot '{robot}' is neither a preset ({', '.join(preset_names())}) nor a URDF file")


def load_robot(robot: str, base_link: str | None = None, tip_link: str | None = None) -> RobotModel:
    """A RobotModel from a preset name (``"ns12-185"``) or a URDF file path: the chain from
    `base_link` to `tip_link` (None: a RobotChoice's, else the root and the single leaf)."""
    base = getattr(robot, "base_link", "") if base_link is None else base_link
    tip = getattr(robot, "tip_link", "") if tip_link is None else tip_link
    return RobotModel.from_urdf_file(robot_urdf_path(str(robot)), base, tip)
