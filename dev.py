#!/usr/bin/env python3
"""Set-up and run rr-toolkit from a fresh clone with nothing but Python >= 3.10.

    python3 dev.py reproduce [--out results]   # main job: chapter's scenarios -> CSV + figures
    python3 dev.py test [pytest args]          # lint (ruff), types (mypy), then the test suite
    python3 dev.py run ARGS...                 # any other command inside the project venv

Each command creates the project virtual environment ``.venv`` if it is missing and (re)installs
the project with its test/plot/backend extras whenever ``pyproject.toml`` changed since the last
install, then runs inside it.  Override the location with ``RR_TOOLKIT_VENV``.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = Path(os.environ.get("RR_TOOLKIT_VENV", ROOT / ".venv"))
BIN = VENV / ("Scripts" if os.name == "nt" else "bin")
STAMP = VENV / ".rr-toolkit-install-stamp"


def _ensure_venv() -> None:
    if not (BIN / "python").exists():
        print(f"[dev] creating virtual environment {VENV}", flush=True)
        venv.EnvBuilder(with_pip=True).create(VENV)
    digest = hashlib.sha256((ROOT / "pyproject.toml").read_bytes()).hexdigest()
    if STAMP.exists() and STAMP.read_text() == digest:
        return
    print("[dev] installing rr-toolkit and its dependencies into the venv", flush=True)
    pip = [str(BIN / "python"), "-m", "pip", "--disable-pip-version-check"]
    subprocess.run([*pip, "install", "-q", "--upgrade", "pip"], check=True)
    subprocess.run([*pip, "install", "-q", "-e", f"{ROOT}[test]"], check=True)
    STAMP.write_text(digest)


def _run(argv: list[str]) -> int:
    return subprocess.run(argv, cwd=ROOT).returncode


def main(argv: list[str]) -> int:
    """Dispatch ``reproduce``, ``test`` or ``run``."""
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in ("reproduce", "test", "run"):
        print(__doc__)
        return 0 if argv and argv[0] in ("-h", "--help") else 2
    _ensure_venv()
    verb, rest = argv[0], argv[1:]
    if verb == "reproduce":
        if "--out" not in rest:
            rest = ["--out", "results", *rest]
        return _run([str(BIN / "rr-toolkit"), "reproduce", *rest])
    if verb == "test":
        folders = ["rr_toolkit", "solvers", "robots", "studies", "tests"]
        checks = (
            ("ruff", [str(BIN / "ruff"), "check", *folders, "dev.py"], "run 'ruff check --fix'"),
            ("mypy", [str(BIN / "mypy"), *folders], "see the errors above"),
        )
        for tool, command, hint in checks:
            print(f"[dev] {tool}", flush=True)
            code = _run(command)
            if code != 0:
                print(f"[dev] {tool} found problems (above); {hint}", flush=True)
                return code
        print("[dev] pytest", flush=True)
        return _run([str(BIN / "python"), "-m", "pytest", *rest])
    return _run([str(BIN / rest[0]), *rest[1:]] if rest and (BIN / rest[0]).exists() else rest)


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
