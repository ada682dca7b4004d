"""rr-toolkit: velocity-level redundancy resolution under uncertain kinematics, compared.

The public names are listed in ``__all__``; everything else is internal.  They are imported
when first used (PEP 562), not with the package: ``import rr_toolkit`` costs no numpy,
Pinocchio, numba or solver import, so the command line can start its figure process before
paying for them.  ``from rr_toolkit import Robot`` works as usual.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rr_toolkit.core.lazy_names import lazy_names

if TYPE_CHECKING:
    from rr_toolkit.core.errors import (
        InvalidInputError,
        ModelFileError,
        RRToolkitError,
        SolverUnavailableError,
        UnknownNameError,
    )
    from rr_toolkit.loop.controller import Controller
    from rr_toolkit.loop.controller_config import ControllerConfig
    from rr_toolkit.loop.dynamic_plant import DynamicPlant
    from rr_toolkit.loop.kinematic_plant import KinematicPlant
    from rr_toolkit.loop.log import SimulationLog
    from rr_toolkit.loop.plant import PLANTS, Plant, PlantStatistics, make_plant
    from rr_toolkit.loop.scenario import Scenario
    from rr_toolkit.loop.scenario_run import run_scenario
    from rr_toolkit.loop.scenarios import load_scenario, scenario_names
    from rr_toolkit.loop.simulator import SimulationConfig, simulate
    from rr_toolkit.model.definition import Limits, ParameterSpec, RobotDefinition
    from rr_toolkit.model.dynamics import DynamicModel
    from rr_toolkit.model.kinematics import KinematicModel
    from rr_toolkit.model.registry import (
        ROBOT_ENTRY_POINT_GROUP,
        ROBOT_TABLE_KEYS,
        check_robot_spec,
        load_robot,
        load_robot_spec,
        robot_definition,
        robot_label,
        robot_names,
    )
    from rr_toolkit.model.robot import Robot
    from rr_toolkit.qp.contract import CONTRACT, SOLVER_ERROR, BackendFailure, BaseSolver, Solver
    from rr_toolkit.qp.families import CATEGORIES, FamilyQP, qp_family
    from rr_toolkit.qp.problem import VelocityQP, build_velocity_qp, velocity_box
    from rr_toolkit.qp.registry import (
        ENTRY_POINT_GROUP,
        SolverInfo,
        available_solvers,
        get_solver,
        known_solvers,
        solver_class,
    )
    from rr_toolkit.qp.result import MalformedResultError, SolveResult, Status, malformed
    from rr_toolkit.qp.solver_settings import (
        INT32_MAX,
        INT64_MAX,
        MAX_TIME_LIMIT_S,
        check_numeric_name,
        check_setting,
        setting_kind,
    )

__version__ = "0.1.0"

__all__ = [
    "CATEGORIES",
    "CONTRACT",
    "ENTRY_POINT_GROUP",
    "INT32_MAX",
    "INT64_MAX",
    "MAX_TIME_LIMIT_S",
    "PLANTS",
    "ROBOT_ENTRY_POINT_GROUP",
    "ROBOT_TABLE_KEYS",
    "SOLVER_ERROR",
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
    "MalformedResultError",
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
    "malformed",
    "qp_family",
    "robot_definition",
    "robot_label",
    "robot_names",
    "run_scenario",
    "scenario_names",
    "setting_kind",
    "simulate",
    "solver_class",
    "velocity_box",
]

#: The module each public name is defined in.
_HOME = {
    "Controller": "loop.controller",
    "ControllerConfig": "loop.controller_config",
    **dict.fromkeys(
        (
            "InvalidInputError",
            "ModelFileError",
            "RRToolkitError",
            "SolverUnavailableError",
            "UnknownNameError",
        ),
        "core.errors",
    ),
    **dict.fromkeys(("CATEGORIES", "FamilyQP", "qp_family"), "qp.families"),
    **dict.fromkeys(("PLANTS", "Plant", "PlantStatistics", "make_plant"), "loop.plant"),
    "DynamicPlant": "loop.dynamic_plant",
    "KinematicPlant": "loop.kinematic_plant",
    "SimulationLog": "loop.log",
    **dict.fromkeys(("VelocityQP", "build_velocity_qp", "velocity_box"), "qp.problem"),
    **dict.fromkeys(("MalformedResultError", "SolveResult", "Status", "malformed"), "qp.result"),
    **dict.fromkeys(("Limits", "ParameterSpec", "RobotDefinition"), "model.definition"),
    "DynamicModel": "model.dynamics",
    "KinematicModel": "model.kinematics",
    **dict.fromkeys(
        (
            "ROBOT_ENTRY_POINT_GROUP",
            "ROBOT_TABLE_KEYS",
            "check_robot_spec",
            "load_robot",
            "load_robot_spec",
            "robot_definition",
            "robot_label",
            "robot_names",
        ),
        "model.registry",
    ),
    "Robot": "model.robot",
    "Scenario": "loop.scenario",
    **dict.fromkeys(("load_scenario", "scenario_names"), "loop.scenarios"),
    "run_scenario": "loop.scenario_run",
    **dict.fromkeys(("SimulationConfig", "simulate"), "loop.simulator"),
    **dict.fromkeys(
        ("CONTRACT", "SOLVER_ERROR", "BackendFailure", "BaseSolver", "Solver"), "qp.contract"
    ),
    **dict.fromkeys(
        (
            "ENTRY_POINT_GROUP",
            "SolverInfo",
            "available_solvers",
            "get_solver",
            "known_solvers",
            "solver_class",
        ),
        "qp.registry",
    ),
    **dict.fromkeys(
        (
            "INT32_MAX",
            "INT64_MAX",
            "MAX_TIME_LIMIT_S",
            "check_numeric_name",
            "check_setting",
            "setting_kind",
        ),
        "qp.solver_settings",
    ),
}


#: ``rr_toolkit.NAME`` imports NAME's module on first use; ``dir(rr_toolkit)`` lists them all.
__getattr__, __dir__ = lazy_names(__name__, _HOME, __all__)
