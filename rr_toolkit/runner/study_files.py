"""A study's output folder: its lock, its destinations, and the record of the files it wrote.

A study writes only its own files inside its ``--out`` folder, never through a symbolic link and
never over a file it did not create (unless ``--overwrite``).  The rules, checked before the
first configuration runs (:func:`check_destinations`) and again before the report and figure
are written:

* **The folder** ``--out DIR`` (:func:`check_folder`) is created if needed; a path that is not
  a folder (or names a ``.csv``) is refused.
* **The lock.**  For the whole run the study holds an exclusive lock (:func:`output_lock`:
  ``fcntl.flock`` on ``DIR/.lock``, which stays behind, empty but for the holder's process
  id): a second run on the same folder stops at once with an error naming the holder.  The
  lock file (:func:`open_lock`) is opened with ``O_NOFOLLOW | O_CREAT``: a lock
  that is a symbolic link, a hard link (``st_nlink > 1``), not a regular file, or that holds
  anything but a process id is not the toolkit's and is refused, left byte for byte as it was.
* **A file destination** (``NAME.md``, ``NAME.png``...) may be absent or a regular file with a
  single link that this study wrote: :data:`RECORD_NAME` (``DIR/.study-files.json``) records
  each file a study wrote by device and inode.  A symbolic link, a folder, a device, a FIFO or a
  hard-linked file is refused always; a regular file the study did not write is refused unless
  ``overwrite``.
* **A folder destination** (a name ending in ``/``: ``runs/``, ``figures/``) may be absent or a
  real folder the study created (recorded like its files; created and recorded before the
  first configuration by :func:`create_folders`); one it did not create is refused unless
  ``overwrite``.  Nothing inside it may be a symbolic link, a device, a FIFO or a hard link.

Errors are :class:`~rr_toolkit.core.errors.InvalidInputError` with one line naming the path,
why, and what to do (the study runner turns them into usage errors, exit 2; :func:`check_folder`
and :func:`output_lock` raise :class:`~rr_toolkit.runner.exit_status.UsageError` themselves).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import re
import stat
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.core.outputs import file_kind, new_file_mode
from rr_toolkit.runner.exit_status import UsageError, usage_checks

__all__ = [
    "LOCK_NAME",
    "RECORD_NAME",
    "check_destinations",
    "check_folder",
    "check_private_file",
    "close_inherited_locks",
    "create_folders",
    "open_lock",
    "output_lock",
    "record_written",
]

#: The lock file every study holds in its output folder.
LOCK_NAME = ".lock"

#: The record of what each study wrote in its folder: ``{study: {name: identity}}``, a file's
#: identity ``[device, inode, size, mtime_ns]`` as it was written (an inode number is reused
#: at once by a new file of the same name), a folder's ``[device, inode]``.
RECORD_NAME = ".study-files.json"
#: What a lock file the toolkit wrote holds: nothing, or a process id and a newline.
_LOCK_TEXT = re.compile(rb"\A(?:\d{1,10}\n?)?\Z")
_MOVE_ASIDE = "move it away or choose another --out"


def _kind(mode: int) -> str:
    return file_kind(mode, folder="a folder")


def _lstat(path: Path) -> os.stat_result | None:
    try:
        return os.lstat(path)
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise InvalidInputError(f"cannot inspect {path}: {exc.strerror}") from None


def check_private_file(path: Path, what: str) -> os.stat_result | None:
    """``path``'s status if it is a regular file with one link, ``None`` if absent; else raise.

    A symbolic link, a hard link or anything but a regular file is refused: writing there
    would write a file that is not the study's.
    """
    info = _lstat(path)
    if info is None:
        return None
    if not stat.S_ISREG(info.st_mode):
        raise InvalidInputError(
            f"{what} {path} is {_kind(info.st_mode)}, not a regular file; a study writes only "
            f"regular files of its own: {_MOVE_ASIDE}"
        )
    if info.st_nlink > 1:
        raise InvalidInputError(
            f"{what} {path} is a hard link ({info.st_nlink} names for one file, maybe a file "
            f"of yours elsewhere); a study never writes through one: {_MOVE_ASIDE}"
        )
    return info


# ------------------------------------------------------------------------------ the lock
def open_lock(path: Path) -> int:
    """Open (or create) the lock file ``path`` without following links; its descriptor.

    Raises :class:`InvalidInputError` (the file untouched) when it is a symbolic link, a hard
    link, not a regular file, or holds anything but a process id.
    """
    flags = os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC
    try:
        fd = os.open(path, flags, 0o666)
    except OSError as exc:
        if exc.errno in (errno.ELOOP, errno.EISDIR):
            shape = "a symbolic link" if exc.errno == errno.ELOOP else "a folder"
            raise InvalidInputError(
                f"the lock file {path} is {shape}, not a lock of the toolkit's (it never writes "
                f"through a link): {_MOVE_ASIDE}"
            ) from None
        raise InvalidInputError(f"cannot open the lock file {path}: {exc.strerror}") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode) or info.st_nlink > 1:
            shape = _kind(info.st_mode) if not stat.S_ISREG(info.st_mode) else "a hard link"
            raise InvalidInputError(
                f"the lock file {path} is {shape}, not a lock of the toolkit's: {_MOVE_ASIDE}"
            )
        if info.st_size > 16 or not _LOCK_TEXT.match(os.pread(fd, 16, 0)):
            raise InvalidInputError(
                f"the lock file {path} holds something else than a process id, so it is not "
                f"a lock of the toolkit's (left as it was): {_MOVE_ASIDE}"
            )
    except BaseException:
        os.close(fd)
        raise
    return fd


_HELD: dict[Path, list[int]] = {}  # folder -> [lock fd, depth] held by this process


def close_inherited_locks() -> None:
    """In a forked worker: drop the parent's lock descriptors (the lock dies with the parent)."""
    for fd, _ in _HELD.values():
        with contextlib.suppress(OSError):
            os.close(fd)
    _HELD.clear()


@contextlib.contextmanager
def output_lock(folder: Path) -> Iterator[None]:
    """Hold the exclusive lock of an output folder (re-entrant within this process).

    The lock file is opened without following links and refused when it is not the toolkit's
    (:func:`open_lock`): a user's file is never rewritten.
    """
    key = Path(folder).resolve()
    if key in _HELD:
        _HELD[key][1] += 1
        try:
            yield
        finally:
            _HELD[key][1] -= 1
        return
    path = key / LOCK_NAME
    with usage_checks():
        fd = open_lock(path)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
        os.close(fd)
        raise UsageError(
            f"{folder} is in use by another run (process {holder} holds {path}); wait for it "
            "to finish or choose another --out"
        ) from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    _HELD[key] = [fd, 1]
    try:
        yield
    finally:
        del _HELD[key]
        os.close(fd)  # releases the lock


def check_folder(folder: Path) -> Path:
    """``folder`` (``--out``), created if needed; a :class:`UsageError` if it cannot be one."""
    folder = Path(folder)
    if folder.suffix.lower() == ".csv" and not folder.is_dir():
        raise UsageError(
            f"--out is a folder (the study writes its CSV, report and figure inside it), "
            f"got {folder}"
        )
    if folder.exists() and not folder.is_dir():
        raise UsageError(f"--out {folder} exists and is not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"cannot create the output folder {folder}: {exc.strerror}") from exc
    return folder


# ------------------------------------------------------------------------------ the record
def _read_record(folder: Path) -> dict[str, dict[str, list[int]]]:
    path = folder / RECORD_NAME
    if check_private_file(path, "the record of the study's files") is None:
        return {}
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
        with os.fdopen(fd, "rb") as handle:
            record = json.loads(handle.read(1 << 20))
    except (OSError, ValueError, RecursionError):
        record = None
    ok = isinstance(record, dict) and all(
        isinstance(files, dict)
        and all(isinstance(v, list) and len(v) in (2, 4) for v in files.values())
        for files in record.values()
    )
    if not ok:
        raise InvalidInputError(
            f"{path} is not the toolkit's record of the files its studies wrote: {_MOVE_ASIDE}"
        )
    return record


def _identity(info: os.stat_result) -> list[int]:
    """What identifies a file as written (:data:`RECORD_NAME`); a folder by device and inode."""
    if stat.S_ISDIR(info.st_mode):
        return [info.st_dev, info.st_ino]
    return [info.st_dev, info.st_ino, info.st_size, info.st_mtime_ns]


def _written_by(
    record: dict[str, dict[str, list[int]]], study: str, name: str, info: os.stat_result
) -> bool:
    return record.get(study, {}).get(name) == _identity(info)


def record_written(folder: Path, study: str, names: Iterable[str]) -> None:
    """Record the destinations ``names`` of ``study`` that exist now as written by it.

    The record is replaced atomically (a new file renamed over it: never written through).
    """
    folder = Path(folder)
    record = _read_record(folder)
    mine = record.setdefault(study, {})
    for name in names:
        info = _lstat(folder / name.rstrip("/"))
        if info is not None and (stat.S_ISREG(info.st_mode) or stat.S_ISDIR(info.st_mode)):
            mine[name] = _identity(info)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f"{RECORD_NAME}.", suffix=".tmp")
    try:
        os.fchmod(fd, new_file_mode())
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            json.dump(record, handle, sort_keys=True)
        os.replace(tmp, folder / RECORD_NAME)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


# ------------------------------------------------------------------------ the destinations
def _check_inside(folder: Path) -> None:
    """Nothing inside a folder destination is a link, a device, a FIFO or a hard link."""
    for root, dirs, files in os.walk(folder):
        for name in [*dirs, *files]:
            path = Path(root) / name
            info = _lstat(path)
            if info is not None and not stat.S_ISDIR(info.st_mode):
                check_private_file(path, "the study's output")
        dirs[:] = [d for d in dirs if not (Path(root) / d).is_symlink()]


def check_destinations(
    folder: Path, study: str, names: Iterable[str], *, overwrite: bool = False
) -> None:
    """Check every destination ``names`` of ``study`` in ``folder`` (module docstring).

    Raises :class:`InvalidInputError` naming the first destination refused.
    """
    folder = Path(folder)
    record = _read_record(folder)
    for name in names:
        path = folder / name.rstrip("/")
        if name.endswith("/"):
            info = _lstat(path)
            if info is None:
                continue
            if not stat.S_ISDIR(info.st_mode):
                raise InvalidInputError(
                    f"the study's folder {path} is {_kind(info.st_mode)}; {_MOVE_ASIDE}"
                )
            _check_inside(path)
        else:
            info = check_private_file(path, "the study's output")
            if info is None:
                continue
        if not overwrite and not _written_by(record, study, name, info):
            raise InvalidInputError(
                f"{path} exists and was not written by this study ({study}); --overwrite "
                f"replaces it, or {_MOVE_ASIDE}"
            )


def create_folders(folder: Path, study: str, names: Iterable[str]) -> None:
    """Create the folder destinations (``name/``) among ``names`` and record them."""
    folders = [n for n in names if n.endswith("/")]
    for name in folders:
        try:
            (Path(folder) / name).mkdir(exist_ok=True)
        except OSError as exc:
            raise InvalidInputError(
                f"cannot create {Path(folder) / name}: {exc.strerror}"
            ) from None
    if folders:
        record_written(folder, study, folders)
