"""The adapters' status tables (solvers/_backend.py): resolved on the installed library."""

from __future__ import annotations

import enum

import pytest
from rr_toolkit.solvers._backend import StatusTable, settings_of

from rr_toolkit.qp.registry import get_solver, solver_class
from rr_toolkit.qp.result import Status

#: The adapters that declare ``statuses`` by member name of their library's status enum.
TABLED = ("osqp", "proxsuite", "clarabel", "highs", "piqp")


class _Codes(enum.IntEnum):
    DONE = 1
    CAPPED = 2
    LOST = 3


def test_a_listed_code_maps_to_its_status_and_any_other_to_error() -> None:
    table = StatusTable(_Codes, {Status.OPTIMAL: ("DONE",), Status.MAX_ITER: ("CAPPED",)})
    assert table[_Codes.DONE] is Status.OPTIMAL
    assert table[2] is Status.MAX_ITER  # an IntEnum member and its integer are one key
    assert table[_Codes.LOST] is Status.ERROR
    assert table["not a code"] is Status.ERROR
    assert len(table) == 2  # a miss adds nothing


def test_a_member_the_library_lacks_fails_loudly() -> None:
    with pytest.raises(AttributeError, match="GONE"):
        StatusTable(_Codes, {Status.OPTIMAL: ("GONE",)})


@pytest.mark.parametrize("name", TABLED)
def test_each_adapter_table_names_distinct_members_of_its_library(name: str) -> None:
    cls = solver_class(name)
    missing = cls.missing_backend()
    if missing is not None:
        pytest.skip(f"{name} not installed ({missing})")
    members = [m for ms in cls.statuses.values() for m in ms]  # type: ignore[attr-defined]
    assert len(members) == len(set(members)), name
    table = get_solver(name)._status  # type: ignore[attr-defined]
    assert len(table) == len(members), f"{name}: two member names are one code"
    assert Status.OPTIMAL in table.values() and Status.ERROR not in table.values()


def test_settings_of_reads_public_attributes_only() -> None:
    class Settings:
        eps_abs = 1e-3
        verbose = False
        _private = 0

    assert settings_of(Settings()) == {"eps_abs": 1e-3, "verbose": False}
