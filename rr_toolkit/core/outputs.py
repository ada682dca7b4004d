"""Where results are written: destinations checked before a run, files replaced atomically.

The rule for every file rr-toolkit writes (``simulate --out/--plot``, ``export-qps --out``,
recorded QPs, study results):

* **Check before the run.** :func:`check_output_file` accepts a regular file (it will be
  replaced) or a path that does not exist yet; it refuses a directory, a device, a FIFO or a
  socket, a parent that is not a writable directory (``/proc``, a read-only mount, a file used
  as a folder) and, given ``suffixes``, an unknown extension.  :func:`check_output_dir` does
  the same for an output folder.  Both raise :class:`~rr_toolkit.core.errors.InvalidInputError` with
  a one-line message naming the option and the path.
* **Symbolic links are followed**: the link's target is written, the link itself is kept.
* **Never a partial file**: :func:`atomic_output` (a handle) and :func:`atomic_path` (a file
  name, for writers such as ``savefig``) write a temporary file next to the resolved target
  and rename it over the target only once the content is complete.
* **The umask is respected**: a new file gets mode ``0o666 & ~umask``; a replaced file keeps
  its mode.
* **An existing file must be replaceable**: a read-only, immutable or append-only target is
  refused before the run (access check, mode bits, inode flags; nothing is written).
* **A failed write is one error**: an :class:`OSError` while writing (a full disk, a folder
  removed during the run...) becomes :class:`OutputWriteError` naming the file; the temporary
  file is removed and the previous file is left as it was.  Temporary names are cut to fit the
  folder's ``NAME_MAX``.
* **No output over an input**: :func:`refuse_collisions` refuses an output that is an input of
  the same run, or another output, by path or by file identity (links, hard links).

Example::

    from rr_toolkit.core.outputs import atomic_output, check_output_file

    target = check_output_file(args.out, what="--out", suffixes=(".csv",))  # before the run
    ...
    with atomic_output(target) as handle:                                   # after it
        handle.write(text)
"""

from __future__ import annotations

import contextlib
import os
import stat
import sys
import tempfile
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import IO, Any

from rr_toolkit.core.errors import InvalidInputError, RRToolkitError

__all__ = [
    "OutputWriteError",
    "atomic_output",
    "atomic_path",
    "atomic_write_text",
    "check_output_dir",
    "check_output_file",
    "existing_folders",
    "file_kind",
    "new_file_mode",
    "refuse_collisions",
    "refuse_vanished",
    "same_file",
]


class OutputWriteError(RRToolkitError):
    """An output could not be written once the work was done (the previous file is intact).

    A full disk, a read-only or vanished folder, a name the file system refuses: found while
    writing, not before the run.  The command line exits with its own code (74) for it.
    """


def _write_error(what: str, target: Path, exc: OSError) -> OutputWriteError:
    reason = exc.strerror or str(exc) or type(exc).__name__
    return OutputWriteError(f"{what} {target}: cannot be written ({reason}); nothing was changed")


def new_file_mode() -> int:
    """Permission bits of a new file under the process umask: ``0o666 & ~umask``."""
    try:  # Linux >= 4.7 shows the umask without changing it (no race with other threads)
        with open("/proc/self/status", encoding="ascii") as handle:
            for line in handle:
                if line.startswith("Umask:"):
                    return 0o666 & ~int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def file_kind(mode: int, folder: str = "a directory") -> str:
    """What a file of this ``st_mode`` is, in words ("a device", "a FIFO", ...).

    ``folder`` names a directory (the studies say "a folder").  A symbolic link shows only in
    an ``lstat`` mode.
    """
    if stat.S_ISLNK(mode):
        return "a symbolic link"
    if stat.S_ISREG(mode):
        return "a regular file"
    if stat.S_ISDIR(mode):
        return folder
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def _nearest_existing_dir(path: Path, what: str) -> Path:
    """The deepest existing ancestor of ``path`` (it must be a directory)."""
    parent = path.parent
    while not parent.exists():
        if parent == parent.parent:
            break
        parent = parent.parent
    if not parent.is_dir():
        raise InvalidInputError(f"{what} {path}: {parent} is not a directory")
    return parent


def _probe_writable(folder: Path, what: str, path: Path) -> None:
    """Create and remove a temporary file in ``folder`` (the only test that holds for root too)."""
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".rr-toolkit-probe-")
    except OSError as exc:
        raise InvalidInputError(
            f"{what} {path}: cannot write in {folder} ({exc.strerror or exc})"
        ) from None
    os.close(fd)
    os.unlink(probe)


def check_output_file(
    path: str | os.PathLike[str],
    *,
    what: str = "output file",
    suffixes: Sequence[str] | None = None,
) -> Path:
    """Check that ``path`` can be written as a file; return the target (symbolic links followed).

    Args:
        path: the destination as given.
        what: how the caller names it in errors (``"--out"``, ``"--plot"``...).
        suffixes: accepted extensions (``(".png", ".pdf")``, case-insensitive); ``None`` = any.

    Raises:
        InvalidInputError: the target exists and is not a regular file, its folder cannot be
            written, or its extension is not one of ``suffixes``.
    """
    given = Path(path)
    if str(path) == "" or given.name in ("", ".", ".."):
        raise InvalidInputError(f"{what} needs a file name, got {str(path)!r}")
    if os.fspath(path).endswith(("/", os.sep)):  # Path("dir/") would drop the slash
        raise InvalidInputError(
            f"{what} {os.fspath(path)!r} ends with '/', a folder; give a file name"
        )
    target = Path(os.path.realpath(given))
    if suffixes is not None and target.suffix.lower() not in {s.lower() for s in suffixes}:
        raise InvalidInputError(
            f"{what} {given}: unknown extension {target.suffix or '(none)'!r}; "
            f"valid extensions are: {', '.join(sorted(suffixes))}"
        )
    try:
        mode = os.stat(target).st_mode
    except FileNotFoundError:
        mode = None
    except OSError as exc:
        raise InvalidInputError(f"{what} {given}: cannot be used ({exc.strerror or exc})") from None
    if mode is not None and not stat.S_ISREG(mode):
        raise InvalidInputError(
            f"{what} {given} is {file_kind(mode)}; give a regular file or a new path"
        )
    _probe_writable(_nearest_existing_dir(target, what), what, given)
    if mode is not None:
        _probe_replaceable(target, what, given)
    return target


def _probe_replaceable(target: Path, what: str, given: Path) -> None:
    """Refuse an existing file that cannot be replaced (read-only, immutable, append-only).

    The access check and the mode bits catch a read-only file (for root too, whom the access
    check lets write); the inode flags (``lsattr``) an immutable or append-only one.
    """
    if not os.access(target, os.W_OK) or not stat.S_IMODE(os.stat(target).st_mode) & 0o222:
        raise InvalidInputError(
            f"{what} {given} is not writable (read-only or immutable); make it writable "
            "or give another path"
        )
    try:  # read-only: opening it for writing would tell file watchers it was written
        fd = os.open(target, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except OSError:  # a write-only file: the access check above is all there is to know
        return
    try:
        locked = _inode_flags(fd) & (_FS_IMMUTABLE_FL | _FS_APPEND_FL)
    finally:
        os.close(fd)
    if locked:
        kind = "immutable" if locked & _FS_IMMUTABLE_FL else "append-only"
        raise InvalidInputError(
            f"{what} {given} is {kind} (chattr); it cannot be replaced: give another path"
        )


#: Linux inode flags (``linux/fs.h``) that forbid replacing a file, and the ioctl reading them.
_FS_IMMUTABLE_FL = 0x10
_FS_APPEND_FL = 0x20
_FS_IOC_GETFLAGS = 0x80086601


def _inode_flags(fd: int) -> int:
    """The file's inode flags (``lsattr``), or 0 where the system or file system has none."""
    if not sys.platform.startswith("linux"):
        return 0
    import fcntl

    buffer = bytearray(8)
    try:
        fcntl.ioctl(fd, _FS_IOC_GETFLAGS, buffer)
    except OSError:
        return 0
    return int.from_bytes(buffer[:4], sys.byteorder)


def check_output_dir(path: str | os.PathLike[str], *, what: str = "output folder") -> Path:
    """Check that ``path`` is a writable directory or a new path; return it resolved.

    Raises:
        InvalidInputError: ``path`` exists and is not a directory, or cannot be written in.
    """
    given = Path(path)
    if str(path) == "":
        raise InvalidInputError(f"{what} needs a folder name, got ''")
    target = Path(os.path.realpath(given))
    if target.exists():
        if not target.is_dir():
            raise InvalidInputError(
                f"{what} {given} is {file_kind(os.stat(target).st_mode)}, not a directory"
            )
        _probe_writable(target, what, given)
    else:
        _probe_writable(_nearest_existing_dir(target, what), what, given)
    return target


def _prepare(
    path: str | os.PathLike[str], what: str, suffixes: Sequence[str] | None
) -> tuple[Path, int]:
    """The checked target (parents created) and the mode its new content gets."""
    target = check_output_file(path, what=what, suffixes=suffixes)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _write_error(what, target, exc) from None
    try:
        return target, stat.S_IMODE(os.stat(target).st_mode)
    except FileNotFoundError:
        return target, new_file_mode()


def _name_max(folder: Path) -> int:
    """The longest file name ``folder``'s file system takes (``NAME_MAX``; 255 if unknown)."""
    try:
        return int(os.pathconf(folder, "PC_NAME_MAX"))
    except (OSError, ValueError):
        return 255


#: Characters :func:`tempfile.mkstemp` adds between the prefix and the suffix.
_RANDOM_CHARS = 8


def _temporary(target: Path, suffix: str) -> tuple[int, str]:
    """``mkstemp`` next to ``target``: ``.NAME.XXXXXXXX<suffix>``, NAME cut to fit NAME_MAX."""
    room = _name_max(target.parent) - _RANDOM_CHARS - len(suffix) - 2
    if room < 1:  # an extension longer than a whole name leaves no room: drop it
        suffix, room = ".tmp", _name_max(target.parent) - _RANDOM_CHARS - 6
    prefix = f".{target.name[: max(1, room)]}."
    return tempfile.mkstemp(dir=target.parent, prefix=prefix, suffix=suffix)


@contextlib.contextmanager
def atomic_output(
    path: str | os.PathLike[str],
    *,
    binary: bool = False,
    what: str = "output file",
    suffixes: Sequence[str] | None = None,
) -> Iterator[IO[Any]]:
    """Open a temporary file next to ``path``'s target; on success rename it over the target.

    The destination is checked again (:func:`check_output_file`); missing parent folders are
    created; on an exception the temporary file is removed and the target is untouched.  Text
    handles are UTF-8 with ``newline=""`` (what :mod:`csv` expects).

    Raises:
        OutputWriteError: an :class:`OSError` while writing (in the ``with`` body too).
    """
    target, mode = _prepare(path, what, suffixes)
    try:
        fd, tmp = _temporary(target, ".tmp")
    except OSError as exc:
        raise _write_error(what, target, exc) from None
    try:
        os.fchmod(fd, mode)
        if binary:
            handle: IO[Any] = os.fdopen(fd, "wb")
        else:
            handle = os.fdopen(fd, "w", encoding="utf-8", newline="")
        with handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, target)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise _write_error(what, target, exc) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def atomic_path(
    path: str | os.PathLike[str],
    *,
    what: str = "output file",
    suffixes: Sequence[str] | None = None,
) -> Iterator[Path]:
    """Yield a temporary path next to ``path``'s target, renamed over the target on success.

    For writers that take a file name, not a handle (``Figure.savefig``, ``np.savez``...): the
    temporary name ends with the target's suffix, so a writer choosing its format by extension
    chooses the same one; it must write exactly that path.  Same rules as :func:`atomic_output`.
    """
    target, mode = _prepare(path, what, suffixes)
    try:
        fd, tmp = _temporary(target, f".tmp{target.suffix}")
    except OSError as exc:
        raise _write_error(what, target, exc) from None
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, mode)
        os.replace(tmp, target)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise _write_error(what, target, exc) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(
    path: str | os.PathLike[str], text: str, *, what: str = "output file"
) -> Path:
    """Write ``text`` to ``path`` with :func:`atomic_output`; returns the target written."""
    with atomic_output(path, what=what) as handle:
        handle.write(text)
    return Path(os.path.realpath(path))


def same_file(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    """Whether ``a`` and ``b`` name one file: the same resolved path or the same inode.

    Symbolic links are followed; hard links share ``(st_dev, st_ino)``; a path that does not
    exist yet equals only the same resolved path.
    """
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        first, second = os.stat(a), os.stat(b)
    except OSError:
        return False
    return (first.st_dev, first.st_ino) == (second.st_dev, second.st_ino)


def refuse_collisions(
    inputs: Iterable[tuple[str, str | os.PathLike[str]]],
    outputs: Iterable[tuple[str, str | os.PathLike[str] | None]],
) -> None:
    """Refuse an output that is one of the run's inputs, or another of its outputs.

    Args:
        inputs: ``(what, path)`` of every file the run reads (``"the URDF (--robot)"``...).
        outputs: ``(option, path)`` of every file it writes; ``None`` paths are skipped.

    Raises:
        InvalidInputError: one line naming the option, the path and the input it would
            overwrite (:func:`same_file`: by resolved path, symbolic or hard link).
    """
    given = [(flag, Path(path)) for flag, path in outputs if path is not None]
    read = [(what, Path(path)) for what, path in inputs]
    for i, (flag, path) in enumerate(given):
        for what, source in read:
            if same_file(path, source):
                raise InvalidInputError(
                    f"{flag} {path} would overwrite {what} ({source}), an input of this run; "
                    "give another path"
                )
        for other_flag, other in given[:i]:
            if same_file(path, other):
                raise InvalidInputError(
                    f"{other_flag} and {flag} name the same file {path}; give each its own path"
                )


def existing_folders(
    outputs: Iterable[tuple[str, str | os.PathLike[str] | None]],
) -> dict[Path, str]:
    """``{folder: option}`` of the outputs' folders that exist now (before a run)."""
    folders: dict[Path, str] = {}
    for flag, path in outputs:
        if path is not None:
            folder = Path(os.path.realpath(path)).parent
            if folder.is_dir():
                folders.setdefault(folder, flag)
    return folders


def refuse_vanished(folders: dict[Path, str]) -> None:
    """Raise :class:`OutputWriteError` if a folder :func:`existing_folders` saw is gone.

    A folder removed during the run is not silently made again: the user removed it.
    """
    for folder, flag in folders.items():
        if not folder.is_dir():
            raise OutputWriteError(
                f"{flag}: the folder {folder} was removed during the run; nothing was written"
            )
