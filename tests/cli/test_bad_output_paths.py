"""Issue 11, kind 1: output paths. Checked before the run; only a regular file or a new path is
written; symbolic links are followed (target written, link kept); the umask is respected; a
failed write leaves the old file as it was."""

from __future__ import annotations

import os
import stat
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from rr_toolkit import InvalidInputError, VelocityQP
from rr_toolkit.analysis.qp_export import export_qps
from rr_toolkit.analysis.recording import RecordedQP, load_records, save_records
from rr_toolkit.core.outputs import (
    atomic_output,
    atomic_path,
    atomic_write_text,
    check_output_dir,
    check_output_file,
    new_file_mode,
)
from rr_toolkit.loop.simulator import SimulationLog


def _fifo(tmp: Path) -> Path:
    path = tmp / "fifo"
    os.mkfifo(path)
    return path


def _file_as_folder(tmp: Path) -> Path:
    (tmp / "plain.txt").write_text("x")
    return tmp / "plain.txt" / "out.csv"


def _link_to_dir(tmp: Path) -> Path:
    (tmp / "folder").mkdir()
    (tmp / "dirlink.csv").symlink_to(tmp / "folder")
    return tmp / "dirlink.csv"


def _link_to_device(tmp: Path) -> Path:
    (tmp / "null.csv").symlink_to("/dev/null")
    return tmp / "null.csv"


# (how to make the bad destination, a fragment of the error)
BAD_FILES: list[tuple[Callable[[Path], Path], str]] = [
    (lambda tmp: Path("/dev/null"), "is a device"),
    (lambda tmp: Path("/dev/full"), "is a device"),
    (lambda tmp: tmp, "is a directory"),
    (lambda tmp: Path("/proc/rr-toolkit.csv"), "cannot write in /proc"),
    (lambda tmp: Path("/proc/self/status"), "cannot write in /proc"),
    (_fifo, "is a FIFO"),
    (_file_as_folder, "Not a directory"),
    (_link_to_dir, "is a directory"),
    (_link_to_device, "is a device"),
    (lambda tmp: tmp / "..", "needs a file name"),
]


def _log() -> SimulationLog:
    log = SimulationLog(4, 6, 6)
    log.cycles = 4
    log.t[:] = np.arange(4) * 1e-3
    return log


def _record() -> RecordedQP:
    qp = VelocityQP(np.eye(3, 6), np.ones(3), -2 * np.ones(6), 2 * np.ones(6))
    return RecordedQP("s", "jaco2", 0, 0.0, qp)


def _by_name(path: Path) -> None:
    with atomic_path(path) as tmp:
        assert tmp.parent == Path(os.path.realpath(path)).parent and tmp.suffix == path.suffix
        tmp.write_bytes(b"written by name\n")


WRITERS: dict[str, Callable[[Path], object]] = {
    "atomic_path": _by_name,
    "write_csv": lambda path: _log().write_csv(path),
    "save_records": lambda path: save_records(path, [_record()]),
    "atomic_write_text": lambda path: atomic_write_text(path, "text\n"),
}


@pytest.mark.parametrize("writer", WRITERS)
@pytest.mark.parametrize(("make", "fragment"), BAD_FILES[:3] + BAD_FILES[5:9])
def test_every_writer_refuses_and_leaves_the_destination_alone(
    writer: str, make: Callable[[Path], Path], fragment: str, tmp_path: Path
) -> None:
    path = make(tmp_path)
    before = os.lstat(path).st_mode if os.path.lexists(path) else None
    with pytest.raises(InvalidInputError, match=fragment):
        WRITERS[writer](path)
    after = os.lstat(path).st_mode if os.path.lexists(path) else None
    assert before == after


@pytest.mark.parametrize("writer", WRITERS)
def test_a_symbolic_link_is_followed_and_kept(writer: str, tmp_path: Path) -> None:
    target = tmp_path / "data" / "target.npz"
    target.parent.mkdir()
    link = tmp_path / "link.npz"
    link.symlink_to(target)  # dangling: the target is created through the link
    WRITERS[writer](link)
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert target.is_file() and target.stat().st_size > 0
    first = target.read_bytes()
    WRITERS[writer](link)  # and replaced through it
    assert link.is_symlink() and target.read_bytes() == first


@pytest.mark.parametrize("umask", [0o022, 0o027, 0o077, 0o002])
def test_new_files_get_the_umask_and_old_files_keep_their_mode(umask: int, tmp_path: Path) -> None:
    old = os.umask(umask)
    try:
        assert new_file_mode() == 0o666 & ~umask
        path = _log().write_csv(tmp_path / "new.csv")
        assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask
    finally:
        os.umask(old)
    path.chmod(0o604)
    _log().write_csv(path)
    assert stat.S_IMODE(path.stat().st_mode) == 0o604


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path: Path) -> None:
    path = tmp_path / "results.csv"
    path.write_text("precious\n")
    with pytest.raises(RuntimeError, match="disk on fire"):
        with atomic_output(path) as handle:
            handle.write("half a fi")
            raise RuntimeError("disk on fire")
    assert path.read_text() == "precious\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.csv"]


@pytest.mark.parametrize(
    ("name", "ok"),
    [("fig.png", True), ("fig.PDF", True), ("fig.svg", True), ("fig.xyz", False), ("fig", False)],
)
def test_suffixes_are_checked_case_insensitively(name: str, ok: bool, tmp_path: Path) -> None:
    suffixes = (".png", ".pdf", ".svg")
    if ok:
        assert check_output_file(tmp_path / name, suffixes=suffixes) == tmp_path / name
    else:
        with pytest.raises(InvalidInputError, match="valid extensions are: .pdf, .png, .svg"):
            check_output_file(tmp_path / name, suffixes=suffixes)


def test_new_parent_folders_are_allowed_and_created(tmp_path: Path) -> None:
    path = tmp_path / "a" / "b" / "run.csv"
    assert check_output_file(path) == path
    assert not (tmp_path / "a").exists()  # the check creates nothing
    _log().write_csv(path)
    assert path.read_text().startswith("t_s,")


# (how to make the bad output folder, a fragment of the error)
BAD_FOLDERS: list[tuple[Callable[[Path], Path], str]] = [
    (lambda tmp: Path("/dev/null"), "is a device"),
    (lambda tmp: _file_as_folder(tmp).parent, "is a regular file"),
    (lambda tmp: Path("/proc/rr-toolkit-qps"), "cannot write in /proc"),
    (_fifo, "is a FIFO"),
]


def _check_file(path: Path) -> None:
    check_output_file(path, what="--out")


def _check_folder(path: Path) -> None:
    check_output_dir(path, what="--out")


def _export(path: Path) -> None:
    export_qps([_record()], path)


@pytest.mark.parametrize(
    ("check", "make", "fragment"),
    [(_check_file, make, fragment) for make, fragment in BAD_FILES]
    + [(check, *bad) for check in (_check_folder, _export) for bad in BAD_FOLDERS],
)
def test_a_bad_output_path_is_refused(
    check: Callable[[Path], None], make: Callable[[Path], Path], fragment: str, tmp_path: Path
) -> None:
    """A file path (``check_output_file``) or a folder (``check_output_dir``, the export)."""
    with pytest.raises(InvalidInputError, match=fragment):
        check(make(tmp_path))


@pytest.mark.parametrize(
    ("inside", "fragment"),
    [
        ("problems", "folder .*/problems is a regular file"),
        ("results", "folder .*/results is a regular file"),
        ("index.csv/", "file .*/index.csv is a directory"),
        ("README.md/", "file .*/README.md is a directory"),
        ("rr_toolkit_qps.py/", "file .*/rr_toolkit_qps.py is a directory"),
    ],
)
def test_what_export_writes_inside_its_folder_is_checked_first(
    inside: str, fragment: str, tmp_path: Path
) -> None:
    from rr_toolkit.analysis.qp_export import check_export_folder

    target = tmp_path / inside.rstrip("/")
    if inside.endswith("/"):
        target.mkdir()
    else:
        target.write_text("not a folder")
    with pytest.raises(InvalidInputError, match=fragment):
        check_export_folder(tmp_path)
    with pytest.raises(InvalidInputError, match=fragment):
        export_qps([_record()], tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == [target.name]


def test_export_through_a_linked_folder(tmp_path: Path) -> None:
    (tmp_path / "real").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "real")
    export_qps([_record()], tmp_path / "link")
    assert (tmp_path / "link").is_symlink()
    assert (tmp_path / "real" / "index.csv").is_file()
    assert len(load_records(save_records(tmp_path / "r.npz", [_record()]))) == 1


def test_simulate_plot_through_a_link_keeps_the_link_and_the_umask(tmp_path: Path, capsys) -> None:
    pytest.importorskip("matplotlib")
    from rr_toolkit.cli import main

    target = tmp_path / "figure.png"
    link = tmp_path / "latest.png"
    link.symlink_to(target)
    old = os.umask(0o027)
    try:
        assert main(["simulate", "--duration", "0.05", "--plot", str(link)]) == 0
    finally:
        os.umask(old)
    assert link.is_symlink() and target.read_bytes()[:4] == b"\x89PNG"
    assert stat.S_IMODE(target.stat().st_mode) == 0o640
    assert sorted(p.name for p in tmp_path.iterdir()) == ["figure.png", "latest.png"]
    assert '"plot"' in capsys.readouterr().out
