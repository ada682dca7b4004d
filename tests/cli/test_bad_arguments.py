"""Issue 11, kind 7: argument parsing. Negative numbers are values (``--theta -0.5,0,1.5``), a
number list starting with ``nan`` is not a parameter-set name, abbreviated flags are refused."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from rr_toolkit.cli import main

THETA = "-0.5,0,1.5,0,0,0"
JACO2 = "-0.2,0.41,-0.01,-0.25,-0.09,-0.21"


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.mark.parametrize(
    "extra",
    [
        [],
        ["--u", "-1,0,0,0,0,1"],
        ["--params", JACO2],
        ["--u", "-1e-3,0,0,0,0,-2", "--params", "-inf,1,1,1,1,1"],
    ],
)
def test_kinematics_takes_negative_values_like_the_equals_form(
    extra: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    joined = ["kinematics", "jaco2", f"--theta={THETA}"]
    joined += [f"{flag}={value}" for flag, value in zip(extra[::2], extra[1::2], strict=True)]
    spaced = run(["kinematics", "jaco2", "--theta", THETA, *extra], capsys)
    assert spaced == run(joined, capsys)
    if "-inf" in " ".join(extra):
        assert spaced[0] == 2 and "--params has non-finite" in spaced[2]
    else:
        assert spaced[0] == 0 and json.loads(spaced[1])["theta"][0] == -0.5


@pytest.mark.parametrize(
    ("flag", "value", "read_back"),
    [
        ("--a-hat0", JACO2, lambda s, row: s["final_a_hat_m"]),
        ("--plant-params", JACO2, lambda s, row: s["true_parameters_m"]),
        ("--theta0", THETA, lambda s, row: [float(row[f"theta_{i}_rad"]) for i in range(1, 7)]),
        ("--gamma", "-1", None),
        ("--k", "-8", None),
        ("--dt", "-1e-3", None),
    ],
)
def test_simulate_takes_negative_values(
    flag: str, value: str, read_back, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run.csv"
    argv = ["simulate", "--duration", "0.002", "--no-adapt", "--out", str(out), flag, value]
    code, stdout, stderr = run(argv, capsys)
    if read_back is None:  # parsed as a value, then refused by the range check
        assert code == 2 and "must be > 0" in stderr
        return
    assert code == 0, stderr
    with out.open() as handle:
        first = next(csv.DictReader(handle))
    got = read_back(json.loads(stdout), first)
    assert got == pytest.approx([float(v) for v in value.split(",")])


@pytest.mark.parametrize("flag", ["--params", "--a-hat0", "--plant-params", "--theta0"])
@pytest.mark.parametrize("first", ["nan", "NaN", "inf", "-inf", "infinity"])
def test_a_number_list_starting_with_nan_is_not_a_set_name(
    flag: str, first: str, capsys: pytest.CaptureFixture[str]
) -> None:
    value = f"{first},1,1,1,1,1"
    if flag == "--params":
        argv = ["kinematics", "jaco2", "--theta", "0,0,0,0,0,0", flag, value]
    else:
        argv = ["simulate", "--duration", "0.01", flag, value]
    code, out, err = run(argv, capsys)
    assert code == 2 and out == ""
    assert f"{flag} has non-finite entries" in err and "parameter set" not in err


@pytest.mark.parametrize("value", ["nominal", "true", "firmware"])
def test_set_names_still_work(value: str, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(["kinematics", "jaco2", "--theta", THETA, "--params", value], capsys)
    assert code == 0 and len(json.loads(out)["params"]) == 6


@pytest.mark.parametrize(
    ("text", "fragment"),
    [("0,,0,0,0,0,0", "no empty entry"), ("0,0,0,0,0,", "no empty entry"), ("0;0", "numbers")],
)
def test_number_lists_are_strict(text: str, fragment: str, capsys) -> None:
    code, _, err = run(["kinematics", "jaco2", "--theta", text], capsys)
    assert code == 2 and fragment in err


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--plant-par", "true"],
        ["simulate", "--dur", "1"],
        ["simulate", "--no-ad"],
        ["simulate", "--speed", "1"],
        ["kinematics", "jaco2", "--the", THETA],
        ["robots", "--js"],
        ["solvers", "--j"],
        ["export-qps", "--out", "x", "--ev", "5"],
    ],
)
def test_abbreviated_flags_are_refused(argv: list[str], capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "unrecognized arguments" in err or "required" in err
