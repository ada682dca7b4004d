"""The settings' ``rr-toolkit simulate`` flags, generated from the one table of settings.

:func:`add_setting_flags` adds the flags of every :data:`~rr_toolkit.loop.settings.SETTINGS`
entry with their help (:attr:`~rr_toolkit.loop.settings.Setting.flags`),
:func:`settings_from_args` reads them back through the setting's kind (the parser a TOML value
goes through too), and :func:`apply_settings` puts them into a scenario.
"""

from __future__ import annotations

import argparse
from typing import Any

from rr_toolkit.loop.settings import BY_NAME, SETTINGS, Flag, Setting

__all__ = ["add_setting_flags", "apply_settings", "settings_from_args"]


def _dest(flag: Flag) -> str:
    return flag.name.lstrip("-").replace("-", "_")


def add_setting_flags(parser: argparse.ArgumentParser) -> None:
    """Add every setting's ``simulate`` flag (but the robot's) to ``parser``, with its help."""
    for setting in SETTINGS:
        for flag in setting.flags:
            text = setting.flag_help(flag)
            if flag.style == "robot":
                continue
            if flag.style in ("off", "on"):
                parser.add_argument(flag.name, action="store_true", help=text)
            elif flag.style == "repeat":
                parser.add_argument(
                    flag.name, action="append", default=[], metavar=flag.metavar, help=text
                )
            else:
                kind = setting.kind
                options: dict[str, Any] = {"metavar": flag.metavar, "help": text}
                flag_type = int if flag.style == "item" else kind.flag_type
                if flag_type is not None:
                    options["type"] = flag_type
                if flag.choices and kind.choices is not None:
                    options["choices"] = tuple(kind.choices())
                parser.add_argument(flag.name, **options)


def _flag_value(setting: Setting, flag: Flag, given: Any) -> Any:
    """The value ``flag`` gives ``setting`` (``None``: not given)."""
    if flag.style == "off":
        return False if given else None
    if flag.style == "on":
        return True if given else None
    if flag.style == "repeat":
        assert setting.kind.from_text is not None  # a table kind parses KEY=VALUE
        return dict(setting.kind.from_text(text, flag.name) for text in given) or None
    if given is None:
        return None
    if flag.style == "item":
        return {flag.key: given}
    from_text = setting.kind.from_text
    return from_text(given, flag.name) if from_text is not None else given


def settings_from_args(args: argparse.Namespace) -> dict[str, Any]:
    """The settings the ``simulate`` flags give (those not given are absent; not the robot's).

    Text values are parsed by their kind (:attr:`ValueKind.from_text`); the kind's check runs
    when they reach the Scenario (:func:`apply_settings`).  A table setting's flags are merged.
    """
    values: dict[str, Any] = {}
    for setting in SETTINGS:
        for flag in setting.flags:
            if flag.style == "robot":
                continue
            value = _flag_value(setting, flag, getattr(args, _dest(flag)))
            if value is None:
                continue
            if isinstance(value, dict) and setting.name in values:
                values[setting.name] = {**values[setting.name], **value}
            else:
                values[setting.name] = value
    return values


def apply_settings(scenario: Any, values: dict[str, Any]) -> Any:
    """``scenario`` with ``values`` (:func:`settings_from_args`'s) in place, every key checked.

    A :attr:`Setting.merge` table is merged into the scenario's own (a flag adds to the file's
    ``plant_settings``); any other value replaces the scenario's.
    """
    merged = dict(values)
    for name, value in values.items():
        if BY_NAME[name].merge:
            merged[name] = {**getattr(scenario, name), **value}
    return scenario.with_overrides(**merged)
