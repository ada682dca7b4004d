"""The rr-toolkit command line: every verb has --help; kinematics prints the chapter's x."""

from __future__ import annotations

import json

import pytest

from rr_toolkit.cli import build_parser, main


def verbs() -> list[str]:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "verb")
    return sorted(sub.choices or {})


@pytest.mark.parametrize("verb", verbs())
def test_every_verb_has_help(verb: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main([verb, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    # reproduce hands its arguments to the study unchanged: the help is the study's own.
    assert (f"rr-toolkit {verb}" in out or verb == "reproduce") and "usage:" in out
    assert len(out) > 100


def test_robots_lists_n_m_l_frame(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["robots"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == ["robot", "n", "m", "l", "frame"]
    assert "jaco2     6  3   6  end_effector" in lines


def test_kinematics_prints_x_and_jacobian(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["kinematics", "jaco2", "--theta", "0.5,0,1.5,0,0,0"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["x"] == pytest.approx([0.0771, 0.3244, 0.2623], abs=5e-5)
    assert len(out["J"]) == 3 and len(out["J"][0]) == 6
    assert "Y" not in out


def test_kinematics_with_u_prints_the_regressor(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["kinematics", "jaco2", "--theta", "0.5,0,1.5,0,0,0", "--u", "1,0,0,0,0,1"]
    assert main([*argv, "--params", "nominal"]) == 0
    out = json.loads(capsys.readouterr().out)
    Ju = [sum(r[k] * u for k, u in enumerate(out["u"])) for r in out["J"]]
    assert out["Y_a"] == pytest.approx(Ju, abs=1e-12)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["kinematics", "ur5", "--theta", "0"], "unknown robot 'ur5'"),
        (["kinematics", "jaco2", "--theta", "0,0"], "must have 6 entries"),
        (["kinematics", "jaco2", "--theta", "0,0,0,0,0,x"], "comma-separated numbers"),
        (["kinematics", "jaco2", "--theta", "0,0,0,0,0,0", "--params", "best"], "parameter set"),
    ],
)
def test_cli_errors_are_one_clear_line(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_the_command_line_runs_openblas_on_one_thread_unless_told(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Its own command line (``main()``) sets OPENBLAS_NUM_THREADS=1 when unset, keeps a
    value the user set, and a call with arguments (a program's) leaves the environment."""
    import os
    import sys

    from rr_toolkit.cli import BLAS_THREADS

    monkeypatch.setattr(sys, "argv", ["rr-toolkit", "--version"])
    for preset, expected in ((None, "1"), ("3", "3")):
        if preset is None:
            monkeypatch.delenv(BLAS_THREADS, raising=False)
        else:
            monkeypatch.setenv(BLAS_THREADS, preset)
        with pytest.raises(SystemExit):
            main()
        assert os.environ[BLAS_THREADS] == expected
    monkeypatch.delenv(BLAS_THREADS)
    with pytest.raises(SystemExit):
        main(["--version"])
    assert BLAS_THREADS not in os.environ
