"""One declaration per setting: every TOML key, dataclass field and flag traces to SETTINGS.

Rule (issue 26.3): each scenario/controller setting is declared once, in
:data:`rr_toolkit.loop.settings.SETTINGS` (name = TOML key, kind, unit, default, help, flags);
the Scenario's fields and defaults, :data:`SCENARIO_KEYS`, the ``simulate`` flags and their help
come from it, ``ControllerConfig`` takes its defaults and checks from it, and
``SimulationConfig`` (its own defaults) agrees with it field by field.  And vice versa:
nothing is declared outside the table.
"""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any

import pytest

from rr_toolkit.core.errors import RRToolkitError
from rr_toolkit.loop.controller_config import ControllerConfig
from rr_toolkit.loop.scenario import Scenario
from rr_toolkit.loop.setting_flags import add_setting_flags, apply_settings, settings_from_args
from rr_toolkit.loop.settings import BY_NAME, SCENARIO_KEYS, SETTINGS
from rr_toolkit.loop.simulator import SimulationConfig

#: ``simulate`` flags that are no scenario setting: the run's solver, outputs and scenario file.
RUN_FLAGS = {
    "-h",
    "--help",
    "--scenario",
    "--frame",
    "--lock-joint",
    "--solver",
    "--setting",
    "--accuracy",
    "--out",
    "--plot",
    "--animate",
}

#: ControllerConfig fields that are no scenario setting of the same name: none.
CONTROLLER_ONLY: set[str] = set()
#: SimulationConfig fields a scenario does not set: the run's own options.
SIMULATION_ONLY = {"record_accuracy", "max_log_bytes"}


def test_each_setting_is_declared_once() -> None:
    names = [setting.name for setting in SETTINGS]
    assert len(names) == len(set(names))
    flags = [flag.name for setting in SETTINGS for flag in setting.flags]
    assert len(flags) == len(set(flags))


def test_the_scenario_fields_are_the_table_in_its_order() -> None:
    fields = [f.name for f in dataclasses.fields(Scenario)]
    assert fields == [setting.name for setting in SETTINGS]
    assert list(SCENARIO_KEYS) == fields  # the TOML schema, key by key


def test_the_scenario_defaults_are_the_tables() -> None:
    scenario = Scenario()
    for setting in SETTINGS:
        assert getattr(scenario, setting.name) == setting.default_value(), setting.name
        assert SCENARIO_KEYS[setting.name] == (setting.kind.check, setting.help)


@pytest.mark.parametrize(
    ("config", "owner", "only"),
    [
        (ControllerConfig, "controller", CONTROLLER_ONLY),
        (SimulationConfig, "simulation", SIMULATION_ONLY),
    ],
)
def test_the_lower_dataclasses_agree_with_the_table(config: type, owner: str, only: set) -> None:
    """Every field of ControllerConfig/SimulationConfig is a setting marked as theirs, and back."""
    fields = {f.name: f for f in dataclasses.fields(config)}
    marked = {setting.name for setting in SETTINGS if setting.config == owner}
    assert set(fields) - only == marked
    instance = config()
    for name in marked:
        assert getattr(instance, name) == BY_NAME[name].lower_default, name


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser()
    add_setting_flags(parser)
    return parser


def test_every_simulate_flag_is_a_setting_or_a_run_flag() -> None:
    from rr_toolkit.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    simulate = sub.choices["simulate"]
    given = {option for action in simulate._actions for option in action.option_strings}
    declared = {flag.name for setting in SETTINGS for flag in setting.flags}
    assert given - RUN_FLAGS == declared
    helps = {
        option: action.help for action in simulate._actions for option in action.option_strings
    }
    for setting in SETTINGS:
        for flag in setting.flags:
            if flag.style != "robot":  # the robot flags' help: the command line's robot arguments
                assert helps[flag.name] == setting.flag_help(flag), flag.name


def test_a_flag_and_a_toml_value_go_through_one_parser() -> None:
    args = _parser().parse_args(
        ["--speed-limit", "urdf", "--alpha", "off", "--k", "4", "--theta0", "0.5,0,1.5,0,0,0"]
    )
    values = settings_from_args(args)
    assert values == {
        "speed_limit_rad_s": "urdf",
        "alpha": "off",
        "k": 4.0,
        "theta0_rad": [0.5, 0.0, 1.5, 0.0, 0.0, 0.0],
    }
    scenario = apply_settings(Scenario(), values)
    assert scenario.speed_limit_rad_s is None  # the check's 'urdf', as in a TOML file
    assert scenario.alpha == "off"
    with pytest.raises(RRToolkitError, match="speed_limit_rad_s must be > 0"):
        apply_settings(Scenario(), settings_from_args(_parser().parse_args(["--speed-limit", "0"])))
    with pytest.raises(RRToolkitError, match="--alpha takes a number"):
        settings_from_args(_parser().parse_args(["--alpha", "fast"]))


def test_table_flags_merge_and_switches_set_booleans() -> None:
    args = _parser().parse_args(
        ["--plant-setting", "gravity=true", "--delay-periods", "2", "--no-adapt"]
    )
    values = settings_from_args(args)
    assert values == {"plant_settings": {"gravity": "true", "delay_periods": 2}, "adapt": False}
    base = Scenario(plant="dynamic", plant_settings={"inner_rate_hz": 5000.0})
    merged = apply_settings(base, values).plant_settings
    assert merged == {"inner_rate_hz": 5000.0, "gravity": "true", "delay_periods": 2}
    assert settings_from_args(_parser().parse_args([])) == {}


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("rho", -1.0),
        ("k", True),
        ("dt_s", 2.0),
        ("speed_limit_rad_s", 0.0),
        ("task", "orientation"),
    ],
)
def test_the_controller_config_checks_as_the_scenario_does(name: str, value: Any) -> None:
    """One check per setting: ControllerConfig refuses with the scenario key's own words."""
    with pytest.raises(RRToolkitError) as scenario:
        Scenario(**{name: value})
    with pytest.raises(RRToolkitError) as config:
        ControllerConfig(**{name: value})
    assert str(config.value) == str(scenario.value)
