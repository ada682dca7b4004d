"""rr-toolkit: velocity-level redundancy resolution under uncertain kinematics, compared.

The public names are listed in ``__all__``; everything else is internal.
"""

from __future__ import annotations

from .controller import Controller, ControllerConfig
from .errors import (
    InvalidInputError,
    ModelFileError,
    RRToolkitError,
    SolverUnavailableError,
    UnknownNameError,
)
from .families import CATEGORIES, FamilyQP, qp_family
from .plant import PLANTS, DynamicPlant, KinematicPlant, Plant, PlantStatistics, make_plant
from .problem import VelocityQP, build_velocity_qp, velocity_box
from .result import SolveResult, Status
from .robot import (
    ROBOT_ENTRY_POINT_GROUP,
    ROBOT_TABLE_KEYS,
    DynamicModel,
    KinematicModel,
    Limits,
    ParameterSpec,
    Robot,
    RobotDefinition,
    check_robot_spec,
    load_robot,
    load_robot_spec,
    robot_definition,
    robot_label,
    robot_names,
)
from .scenarios import Scenario, load_scenario, run_scenario, scenario_names
from .simulator import SimulationConfig, SimulationLog, simulate
from .solver import (
    CONTRACT,
    ENTRY_POINT_GROUP,
    BackendFailure,
    BaseSolver,
    Solver,
    SolverInfo,
    available_solvers,
    check_numeric_name,
    check_setting,
    get_solver,
    known_solvers,
    solver_class,
)

__version__ = "0.1.0"

__all__ = [
    "CATEGORIES",
    "CONTRACT",
    "ENTRY_POINT_GROUP",
    "PLANTS",
    "ROBOT_ENTRY_POINT_GROUP",
    "ROBOT_TABLE_KEYS",
    "BackendFailure",
    "BaseSolver",
    "Controller",
    "ControllerConfig",
    "DynamicModel",
    "DynamicPlant",
    "FamilyQP",
    "InvalidInputError",
    "KinematicModel",
    "KinematicPlant",
    "Limits",
    "ModelFileError",
    "ParameterSpec",
    "Plant",
    "PlantStatistics",
    "RRToolkitError",
    "Robot",
    "RobotDefinition",
    "Scenario",
    "SimulationConfig",
    "SimulationLog",
    "SolveResult",
    "Solver",
    "SolverInfo",
    "SolverUnavailableError",
    "Status",
    "UnknownNameError",
    "VelocityQP",
    "__version__",
    "available_solvers",
    "build_velocity_qp",
    "check_numeric_name",
    "check_robot_spec",
    "check_setting",
    "get_solver",
    "known_solvers",
    "load_robot",
    "load_robot_spec",
    "load_scenario",
    "make_plant",
    "qp_family",
    "robot_definition",
    "robot_label",
    "robot_names",
    "run_scenario",
    "scenario_names",
    "simulate",
    "solver_class",
    "velocity_box",
]
