"""dev.py's install step compiles the closed loop's kernels by running ``WARM_UP_RUNS``.

Each run must succeed and run on the compiled loop, or the warm-up compiles nothing and prints
a warning to every newcomer (it once did: 10 cycles of the chapter's circle all fall back).
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from rr_toolkit.cli import main

ROOT = Path(__file__).resolve().parents[1]


def _warm_up_runs() -> tuple[tuple[str, ...], ...]:
    spec = importlib.util.spec_from_file_location("dev_for_warm_up", ROOT / "dev.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    runs: tuple[tuple[str, ...], ...] = module.WARM_UP_RUNS
    return runs


@pytest.mark.parametrize("run", _warm_up_runs(), ids=lambda run: "-".join(run[:5]))
def test_each_warm_up_run_succeeds_on_the_compiled_loop(
    run: tuple[str, ...], capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("RR_TOOLKIT_ENGINE", raising=False)
    assert main(list(run)) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["loop"] == "compiled"
    assert summary["compiled_loop_cycles"] > 0
