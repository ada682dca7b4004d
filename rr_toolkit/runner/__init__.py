"""The study runner: flags, the guarded results file, executors, clean stops.

Built on every layer below it; the studies (:mod:`rr_toolkit.studies`) sit on it and use it as
``from rr_toolkit import runner`` (every name below).  One module per concept:

* :mod:`~rr_toolkit.runner.flags`: the flags every study takes, grid options that follow
  ``--quick``;
* :mod:`~rr_toolkit.runner.study_robot`: ``--robot/--frame/--lock-joint/--task``
  (:mod:`~rr_toolkit.runner.arguments`: the parsers the command line shares);
* :mod:`~rr_toolkit.runner.sweep`: the grid, its rows and :func:`run_sweep`;
* :mod:`~rr_toolkit.runner.executors`: this process, a process pool or a Dask cluster;
* :mod:`~rr_toolkit.runner.results_file`: the results file, checked before a resume;
* :mod:`~rr_toolkit.runner.study_files`: the output folder, its lock and its destinations;
* :mod:`~rr_toolkit.runner.study`: a study's ``main``, its output folder and its report;
* :mod:`~rr_toolkit.runner.exit_status`: the exit statuses and the errors behind them;
* :mod:`~rr_toolkit.runner.study_stop`: SIGINT, SIGTERM and the workers.

The names are imported when first used (PEP 562), not with the package: the command line
imports :mod:`rr_toolkit.runner.arguments` without paying for numpy, Pinocchio or a solver.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rr_toolkit.core.lazy_names import lazy_names

if TYPE_CHECKING:
    from rr_toolkit.runner.executors import SCHEDULER_TIMEOUT_S
    from rr_toolkit.runner.exit_status import (
        EXIT_ALL_FAILED,
        EXIT_OK,
        EXIT_STATUS_HELP,
        EXIT_STOPPED_HELP,
        EXIT_USAGE,
        EXIT_WRITE_FAILED,
        StudyWriteError,
        UsageError,
        WorkerDiedError,
        usage_checks,
    )
    from rr_toolkit.runner.flags import (
        QuickDefault,
        StudyParser,
        add_duration_argument,
        add_grid_argument,
        add_study_arguments,
        check_solvers,
        non_negative_float,
        non_negative_int,
        positive_float,
        positive_int,
        study_parser,
    )
    from rr_toolkit.runner.results_file import read_rows
    from rr_toolkit.runner.study import (
        TIMING_NOTE,
        StudyOutput,
        machine_label,
        open_output,
        report_destinations,
        run_as_script,
        run_study,
        study_entry,
        study_main,
    )
    from rr_toolkit.runner.study_files import LOCK_NAME, output_lock
    from rr_toolkit.runner.study_robot import (
        OWN_ROBOTS,
        RobotChoice,
        add_robot_arguments,
        robot_choice,
        spec_text,
    )
    from rr_toolkit.runner.sweep import (
        NOT_A_COLUMN,
        RunRow,
        Sweep,
        columns,
        config_row,
        empty_row,
        run_sweep,
        run_sweep_from_args,
    )

__all__ = [
    "EXIT_ALL_FAILED",
    "EXIT_OK",
    "EXIT_STATUS_HELP",
    "EXIT_STOPPED_HELP",
    "EXIT_USAGE",
    "EXIT_WRITE_FAILED",
    "LOCK_NAME",
    "NOT_A_COLUMN",
    "OWN_ROBOTS",
    "SCHEDULER_TIMEOUT_S",
    "TIMING_NOTE",
    "add_duration_argument",
    "add_grid_argument",
    "add_robot_arguments",
    "add_study_arguments",
    "check_solvers",
    "columns",
    "config_row",
    "empty_row",
    "machine_label",
    "non_negative_float",
    "non_negative_int",
    "open_output",
    "output_lock",
    "positive_float",
    "positive_int",
    "QuickDefault",
    "read_rows",
    "report_destinations",
    "robot_choice",
    "RobotChoice",
    "run_as_script",
    "run_study",
    "run_sweep",
    "run_sweep_from_args",
    "RunRow",
    "spec_text",
    "study_entry",
    "study_main",
    "study_parser",
    "StudyOutput",
    "StudyParser",
    "StudyWriteError",
    "Sweep",
    "usage_checks",
    "UsageError",
    "WorkerDiedError",
]

#: The module (of this package) each public name is defined in.
_HOME = {
    "SCHEDULER_TIMEOUT_S": "executors",
    **dict.fromkeys(
        (
            "EXIT_ALL_FAILED",
            "EXIT_OK",
            "EXIT_STATUS_HELP",
            "EXIT_STOPPED_HELP",
            "EXIT_USAGE",
            "EXIT_WRITE_FAILED",
            "StudyWriteError",
            "UsageError",
            "WorkerDiedError",
            "usage_checks",
        ),
        "exit_status",
    ),
    **dict.fromkeys(
        (
            "QuickDefault",
            "StudyParser",
            "add_duration_argument",
            "add_grid_argument",
            "add_study_arguments",
            "check_solvers",
            "non_negative_float",
            "non_negative_int",
            "positive_float",
            "positive_int",
            "study_parser",
        ),
        "flags",
    ),
    "read_rows": "results_file",
    **dict.fromkeys(
        (
            "TIMING_NOTE",
            "StudyOutput",
            "machine_label",
            "open_output",
            "report_destinations",
            "run_as_script",
            "run_study",
            "study_entry",
            "study_main",
        ),
        "study",
    ),
    **dict.fromkeys(
        (
            "LOCK_NAME",
            "output_lock",
        ),
        "study_files",
    ),
    **dict.fromkeys(
        (
            "OWN_ROBOTS",
            "RobotChoice",
            "add_robot_arguments",
            "robot_choice",
            "spec_text",
        ),
        "study_robot",
    ),
    **dict.fromkeys(
        (
            "NOT_A_COLUMN",
            "RunRow",
            "Sweep",
            "columns",
            "config_row",
            "empty_row",
            "run_sweep",
            "run_sweep_from_args",
        ),
        "sweep",
    ),
}

__getattr__, __dir__ = lazy_names(__name__, _HOME, __all__)
