"""Writing a file so that nothing is lost: the target checked, the new content written beside
it and renamed onto it once complete.

The new content goes to a file beside the target, which is renamed onto it once complete
(after an fsync), so a crash leaves the old file or the new one. The target must be a regular
file or not exist: a directory, a device, a FIFO or a socket at the path is refused (a rename
would replace it). A symbolic link is followed: the file it leads to is replaced and the link
stays. Errors name the path asked for, never the file beside it.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path

from hrca.errors import FileWriteError, InvalidInputError

_KINDS = {
    stat.S_IFDIR: "a directory",
    stat.S_IFCHR: "a character device",
    stat.S_IFBLK: "a block device",
    stat.S_IFIFO: "a FIFO (named pipe)",
    stat.S_IFSOCK: "a socket",
}


def writable_target(path: str | os.PathLike) -> Path:
    """The file that writing `path` replaces.

    `path`, or the file a symbolic link at `path` leads to.

    Raises
    ------
    InvalidInputError
        If that exists and is not a regular file (a directory, a device, a FIFO, a socket).
    """
    path = Path(path)
    target = path.resolve() if path.is_symlink() else path
    try:
        mode = target.stat().st_mode
    except OSError:  # nothing there (or a parent is no directory: the write says so)
        return target
    if not stat.S_ISREG(mode):
        shown = str(path) if target == path else f"{path} (a link to {target})"
        kind = _KINDS.get(stat.S_IFMT(mode), "not a regular file")
        raise InvalidInputError(f"{shown} is {kind}, not a file: give the path of a file to write")
    return target


def make_folder(path: str | os.PathLike) -> Path:
    """Create the folder of `path`'s target (see `writable_target`) and return the target.

    Raises
    ------
    InvalidInputError
        As `writable_target`.
    FileWriteError
        If the folder cannot be created (a part of it is a file, no permission).
    """
    target = writable_target(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        blocking = next((p for p in target.parents if p.exists() and not p.is_dir()), None)
        reason = None if blocking is None else f"{blocking} is a file, not a directory"
        raise write_error(path, error, reason) from error
    return target


def write_error(
    path: str | os.PathLike, error: OSError, reason: str | None = None
) -> FileWriteError:
    """A `FileWriteError` for `error` met while writing `path`.

    It names `path` (not the file beside it that the OS names), or gives `reason` if given.
    """
    failure = FileWriteError(f"cannot write {path}: {reason or error.strerror or error}")
    failure.errno = error.errno
    return failure


def replace_file(finished: str | os.PathLike, path: str | os.PathLike) -> None:
    """Put the complete file `finished` (beside `path`'s target) in its place.

    fsync it, give it a new file's permissions, rename it onto the target, fsync the folder.

    Raises
    ------
    InvalidInputError
        If the target is no longer a regular file (as `writable_target`).
    FileWriteError
        If the OS refuses (the message names `path`).
    """
    target = writable_target(path)
    try:
        handle = os.open(finished, os.O_RDONLY)
        try:
            os.fsync(handle)
        finally:
            os.close(handle)
        os.chmod(finished, 0o666 & ~_umask())  # mkstemp makes it private (0600)
        os.replace(finished, target)
        directory = os.open(target.parent, os.O_RDONLY)
        try:
            os.fsync(directory)  # the rename itself survives a crash
        finally:
            os.close(directory)
    except OSError as error:
        raise write_error(path, error) from error


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary file beside `path`'s target for the caller to write.

    ``.NAME.XXXXXXXX.tmp``, put in place of the target (`replace_file`) when the block ends,
    removed if it raises.

    Raises
    ------
    InvalidInputError, FileWriteError
        As `make_folder` and `replace_file`; the caller's errors pass unchanged.
    """
    target = make_folder(path)
    try:
        handle, name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    except OSError as error:
        raise write_error(path, error) from error
    os.close(handle)
    temporary = Path(name)
    try:
        yield temporary
        replace_file(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def refuse_same_file(path: str | os.PathLike, source: str | os.PathLike, what: str) -> None:
    """Refuse to write `path` if it is the file `source`, which writing it would destroy.

    Parameters
    ----------
    path : str or os.PathLike
        The file to be written.
    source : str or os.PathLike
        The file it must not be (by any name: a link, another spelling).
    what : str
        What `source` is, for the message.

    Raises
    ------
    InvalidInputError
        If `path` is `source`.
    """
    try:
        same = os.path.samefile(path, source)
    except OSError:  # one of them does not exist
        same = False
    if same:
        raise InvalidInputError(
            f"{path} is {what} {source} itself: writing it would destroy it; choose another file"
        )


def _umask() -> int:
    """The process's file-mode creation mask."""
    mask = os.umask(0)
    os.umask(mask)
    return mask
