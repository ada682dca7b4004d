#!/usr/bin/env python3
"""Set-up and run rr-toolkit from a fresh clone with nothing but Python >= 3.10.

    python3 dev.py reproduce [--out results]   # main job: chapter's scenarios -> CSV + figures
    python3 dev.py test [pytest args]          # lint (ruff), types (mypy), then the test suite
    python3 dev.py run ARGS...                 # any other command inside the project venv
    python3 dev.py lock                        # re-resolve requirements.lock from pyproject.toml

Each command creates the project virtual environment ``.venv`` if it is missing and (re)installs
it whenever ``pyproject.toml`` or ``requirements.lock`` changed since the last install, then runs
inside it.  The environment is the locked one: every package at the version pinned in
``requirements.lock`` (installed with ``--no-deps``, then ``pip check``), and the project itself
editable with its test/plot/backend extras.  The lock was resolved on CPython 3.11 for Linux
x86-64 (its header says so); on another Python or platform the extras are resolved from
``pyproject.toml`` instead, with a warning.  ``python3 dev.py lock`` refreshes the lock: it
resolves ``.[test]`` into a scratch venv and writes what pip installed there.  Override the venv
location with ``RR_TOOLKIT_VENV``.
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


LOCK = ROOT / "requirements.lock"


def _lock_target() -> str:
    """The interpreter and platform a lock is for, as its header names them."""
    import platform

    major, minor = sys.version_info[:2]
    return f"cpython-{major}.{minor}-{sys.platform}-{platform.machine()}"


def _lock_applies() -> bool:
    """True when ``requirements.lock`` exists and was resolved for this interpreter/platform."""
    if not LOCK.exists():
        return False
    header = LOCK.read_text().splitlines()[:3]
    return any(line == f"# target: {_lock_target()}" for line in header)


def _pip(python: Path) -> list[str]:
    return [str(python), "-m", "pip", "--disable-pip-version-check"]


def _ensure_venv() -> None:
    if not (BIN / "python").exists():
        print(f"[dev] creating virtual environment {VENV}", flush=True)
        venv.EnvBuilder(with_pip=True).create(VENV)
    sources = (ROOT / "pyproject.toml").read_bytes() + (LOCK.read_bytes() if LOCK.exists() else b"")
    digest = hashlib.sha256(sources).hexdigest()
    if STAMP.exists() and STAMP.read_text() == digest:
        return
    pip = _pip(BIN / "python")
    if _lock_applies():
        print("[dev] installing the locked environment (requirements.lock)", flush=True)
        subprocess.run([*pip, "install", "-q", "--no-deps", "-r", str(LOCK)], check=True)
        subprocess.run([*pip, "install", "-q", "--no-deps", "-e", f"{ROOT}"], check=True)
        subprocess.run([*pip, "check"], check=True)
    else:
        print(
            f"[dev] warning: requirements.lock is not for {_lock_target()}; resolving the "
            "dependencies from pyproject.toml (newest versions)",
            flush=True,
        )
        subprocess.run([*pip, "install", "-q", "--upgrade", "pip"], check=True)
        subprocess.run([*pip, "install", "-q", "-e", f"{ROOT}[test]"], check=True)
    _compile_kernels()
    STAMP.write_text(digest)


#: The runs that compile the closed loop's kernels at install: each must exit 0 and run on the
#: compiled loop (tests/test_dev_warm_up.py checks both). 0.5 s of the chapter's circle: its
#: first ~0.1 s fall back (θ(0) is near singular), so a shorter run never reaches the solver.
WARM_UP_RUNS = tuple(
    ("simulate", "--scenario", "circle", "--solver", solver, "--duration", "0.5")
    for solver in ("exact", "rnn")
)


def _compile_kernels() -> None:
    """Compile the closed loop's numba kernels once, at install, into numba's on-disk cache.

    Otherwise the first ``simulate``/``reproduce`` of a fresh install pays it (about a minute on
    a loaded 2-core machine); a failure here is not fatal: the run that needs them compiles.
    """
    print("[dev] compiling the numba kernels once (later runs load them)", flush=True)
    for run in WARM_UP_RUNS:
        command = [str(BIN / "rr-toolkit"), *run]
        done = subprocess.run(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        if done.returncode != 0:
            reason = done.stderr.strip().splitlines()[-1:] or ["no message"]
            said = f"{' '.join(run)} failed ({reason[0]})"
            print(f"[dev] warning: {said}; kernels compile on first use")


def _write_lock() -> int:
    """Resolve ``.[test]`` into a scratch venv and write its packages to requirements.lock."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="rr-toolkit-lock-") as scratch:
        env = Path(scratch) / "venv"
        venv.EnvBuilder(with_pip=True).create(env)
        python = env / ("Scripts" if os.name == "nt" else "bin") / "python"
        print("[dev] resolving .[test] into a scratch venv", flush=True)
        subprocess.run([*_pip(python), "install", "-q", "--upgrade", "pip"], check=True)
        subprocess.run([*_pip(python), "install", "-q", f"{ROOT}[test]"], check=True)
        frozen = subprocess.run(
            [*_pip(python), "freeze", "--exclude", "rr-toolkit"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout
    pins = sorted((line for line in frozen.splitlines() if "==" in line), key=str.lower)
    header = [
        "# requirements.lock: the test and main-job environment, every package pinned.",
        "# Refresh with `python3 dev.py lock` (resolves pyproject.toml's .[test] afresh).",
        f"# target: {_lock_target()}",
    ]
    LOCK.write_text("\n".join([*header, *pins]) + "\n")
    print(f"[dev] wrote {LOCK.name}: {len(pins)} packages", flush=True)
    return 0


def _run(argv: list[str]) -> int:
    return subprocess.run(argv, cwd=ROOT).returncode


def main(argv: list[str]) -> int:
    """Dispatch ``reproduce``, ``test``, ``run`` or ``lock``."""
    verbs = ("reproduce", "test", "run", "lock")
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in verbs:
        print(__doc__)
        return 0 if argv and argv[0] in ("-h", "--help") else 2
    if argv[0] == "lock":
        return _write_lock()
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
