"""rr-toolkit: velocity-level redundancy resolution under uncertain kinematics, compared.

The public names are listed in ``__all__``; everything else is internal.
"""

from __future__ import annotations

from .errors import (
    InvalidInputError,
    ModelFileError,
    RRToolkitError,
    SolverUnavailableError,
    UnknownNameError,
)
from .robot import KinematicModel, Limits, Robot, load_robot, robot_names

__version__ = "0.1.0"

__all__ = [
    "InvalidInputError",
    "KinematicModel",
    "Limits",
    "ModelFileError",
    "RRToolkitError",
    "Robot",
    "SolverUnavailableError",
    "UnknownNameError",
    "__version__",
    "load_robot",
    "robot_names",
]
