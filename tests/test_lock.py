"""The locked environment: requirements.lock is what the test command installs and runs on.

``python3 dev.py test`` installs every pin of ``requirements.lock`` (``--no-deps``) when the
lock's target is this interpreter and platform; these tests hold the lock against the
environment they run in and against ``pyproject.toml`` (a dependency added there and not
re-locked fails here, with the refresh command).
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import re
import sys
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
LOCK = ROOT / "requirements.lock"


def _dev() -> object:
    spec = importlib.util.spec_from_file_location("dev", ROOT / "dev.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _pins() -> dict[str, str]:
    pins: dict[str, str] = {}
    for line in LOCK.read_text().splitlines():
        if line.startswith("#") or not line.strip():
            continue
        name, version = line.split("==")
        pins[canonicalize_name(name)] = version
    return pins


def _locked_here() -> bool:
    return bool(_dev()._lock_applies())  # type: ignore[attr-defined]


def test_the_lock_names_its_target_and_pins_every_line() -> None:
    lines = LOCK.read_text().splitlines()
    assert any(re.fullmatch(r"# target: cpython-\d+\.\d+-\w+-\w+", line) for line in lines[:3])
    body = [line for line in lines if line and not line.startswith("#")]
    assert body and all(re.fullmatch(r"[A-Za-z0-9_.\-]+==[^=\s]+", line) for line in body)


@pytest.mark.skipif(not LOCK.exists(), reason="no requirements.lock")
def test_the_environment_is_the_locked_one() -> None:
    if not _locked_here():
        pytest.skip(f"requirements.lock is for another interpreter/platform than {sys.version}")
    wrong = []
    for name, version in _pins().items():
        try:
            installed = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            wrong.append(f"{name}=={version} not installed")
            continue
        if installed != version:
            wrong.append(f"{name}: {installed} installed, {version} locked")
    assert not wrong, "run 'python3 dev.py test' (it installs the lock):\n" + "\n".join(wrong)


def _requirements(extra: str, project: dict, seen: set[str]) -> list[Requirement]:
    """The requirements of ``rr-toolkit[extra]``, self-references expanded."""
    out: list[Requirement] = []
    for text in project["optional-dependencies"][extra]:
        requirement = Requirement(text)
        if canonicalize_name(requirement.name) == "rr-toolkit":
            for inner in sorted(requirement.extras - seen):
                seen.add(inner)
                out += _requirements(inner, project, seen)
        else:
            out.append(requirement)
    return out


def test_every_dependency_of_the_test_environment_is_locked() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    wanted = [Requirement(text) for text in project["dependencies"]]
    wanted += _requirements("test", project, {"test"})
    pins = _pins()
    stale = []
    for requirement in wanted:
        if requirement.marker is not None and not requirement.marker.evaluate():
            continue
        version = pins.get(canonicalize_name(requirement.name))
        if version is None or version not in requirement.specifier:
            stale.append(f"{requirement} (locked: {version})")
    assert not stale, "refresh the lock with 'python3 dev.py lock':\n" + "\n".join(stale)
