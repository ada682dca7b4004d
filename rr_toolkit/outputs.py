"""Where results are written: destinations checked before a run, files replaced atomically.

The rule for every file rr-toolkit writes (``simulate --out/--plot``, ``export-qps --out``,
recorded QPs, study results):

* **Check before the run.** :func:`check_output_file` accepts a regular file (it will be
  replaced) or a path that does not exist yet; it refuses a directory, a device, a FIFO or a
  socket, a parent that is not a writable directory (``/proc``, a read-only mount, a file used
  as a folder) and, given ``suffixes``, an unknown extension.  :func:`check_output_dir` does
  the same for an output folder.  Both raise :class:`~rr_toolkit.errors.InvalidInputError` with
  a one-line message naming the option and the path.
* **Symbolic links are followed**: the link's target is written, the link itself is kept.
* **Never a partial file**: :func:`atomic_output` (a handle) and :func:`atomic_path` (a file
  name, for writers such as ``savefig``) write a temporary file next to the resolved target
  and rename it over the target only once the content is complete.
* **The umask is respected**: a new file gets mode ``0o666 & ~umask``; a replaced file keeps
  its mode.

Example::

    from rr_toolkit.outputs import atomic_output, check_output_file

    target = check_output_file(args.out, what="--out", suffixes=(".csv",))  # before the run
    ...
    with atomic_output(target) as handle:                                   # after it
        handle.write(text)
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import IO, Any

from .errors import InvalidInputError

__all__ = [
    "atomic_output",
    "atomic_path",
    "atomic_write_text",
    "check_output_dir",
    "check_output_file",
    "new_file_mode",
]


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


def _kind(mode: int) -> str:
    if stat.S_ISREG(mode):
        return "a regular file"
    if stat.S_ISDIR(mode):
        return "a directory"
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
            f"{what} {given} is {_kind(mode)}; give a regular file or a new path"
        )
    _probe_writable(_nearest_existing_dir(target, what), what, given)
    return target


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
                f"{what} {given} is {_kind(os.stat(target).st_mode)}, not a directory"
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
    target.parent.mkdir(parents=True, exist_ok=True)
    try:
        return target, stat.S_IMODE(os.stat(target).st_mode)
    except FileNotFoundError:
        return target, new_file_mode()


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
    """
    target, mode = _prepare(path, what, suffixes)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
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
    fd, tmp = tempfile.mkstemp(
        dir=target.parent, prefix=f".{target.name}.", suffix=f".tmp{target.suffix}"
    )
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, mode)
        os.replace(tmp, target)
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
