"""One ``--quick`` run of each study per test session, shared by the study test modules.

The run happens with the working directory set to a fresh folder ``root`` and ``--out`` two
levels below it (``root/nested/out``), so a test can check that every file the study wrote
landed inside ``--out``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import pytest

_RUNS: dict[str, tuple[Path, Path]] = {}


def study_name(module: ModuleType) -> str:
    """``rr_toolkit.studies.robustness`` -> ``robustness``."""
    return module.__name__.rsplit(".", 1)[-1]


def quick_run(module: ModuleType, factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """``(root, out)`` of the session's ``--quick`` run of ``module`` (run on first use)."""
    name = study_name(module)
    if name not in _RUNS:
        root = factory.mktemp(f"{name}-root")
        out = root / "nested" / "out"
        here = Path.cwd()
        os.chdir(root)
        try:
            code = module.main(["--quick", "--no-progress", "--out", str(out)])
        finally:
            os.chdir(here)
        assert code == 0, f"{name} --quick exited {code}"
        _RUNS[name] = (root, out)
    return _RUNS[name]


def results_file(out: Path) -> Path:
    """The study's results file: the CSV in ``out`` whose header starts with ``run_key``."""
    found = [p for p in sorted(out.glob("*.csv")) if p.read_text().startswith("run_key,")]
    assert len(found) == 1, found
    return found[0]


@dataclass
class ToyRow:
    """The row of the toy sweeps in the runner's tests (one column of each kind)."""

    run_key: str
    status: str
    message: str
    x: int
    y: float
    flag: bool
    label: str


def docs_study(monkeypatch: pytest.MonkeyPatch) -> ModuleType:
    """The example study of docs/studies.md, run as written, as the module ``damping``."""
    import sys

    text = (Path(__file__).parents[1] / "docs" / "studies.md").read_text(encoding="utf-8")
    source = text.split("```python\n", 1)[1].split("```", 1)[0]
    module = ModuleType("damping")
    monkeypatch.setitem(sys.modules, "damping", module)
    exec(compile(source, "docs/studies.md", "exec"), module.__dict__)  # noqa: S102
    return module
