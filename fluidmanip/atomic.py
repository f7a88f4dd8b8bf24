"""Writes that leave either the finished result or nothing: a temporary name, then a rename.

:func:`atomic_file` yields a temporary path beside the destination (same directory, so the final
:func:`os.replace` is atomic on POSIX file systems) and renames it onto the destination only when
the block finishes without an exception; otherwise the temporary file is removed. The result gets
the permissions a plain ``open`` would give it (``0666`` less the umask), not the temporary's ``0600``.
:func:`atomic_dir` does the same for a directory of many files (a per-frame export): the files are
written into a hidden sibling directory that is renamed to the destination at the end.

Temporary names are ``.NAME.HOST~PID.XXXXXXXX.tmp[SUFFIX]``: a process killed with SIGKILL cannot remove
its temporary, so the next writer of ``NAME`` calls :func:`remove_stale_temporaries`, which deletes the
temporaries of ``NAME`` whose writer ran on this host and is no longer alive (a writer on another host
sharing the file system, or one still running, keeps its file).
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import shutil
import socket
import sys
import tempfile
from pathlib import Path
from typing import Iterator

from fluidmanip.errors import FluidmanipError, NoSpaceError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _plain_mode(path: str | os.PathLike, directory: bool) -> None:
    # mkstemp / mkdtemp create private (0600 / 0700) entries; the result should carry the
    # permissions an ordinary open() or mkdir() would have given it.
    os.chmod(path, (0o777 if directory else 0o666) & ~_umask())


def _host() -> str:
    # "~" and "." separate the fields of a temporary's name; a host name never holds "~".
    return socket.gethostname().replace("~", "-") or "localhost"


def _prefix(path: Path) -> str:
    return f".{path.name}.{_host()}~{os.getpid()}."


def pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists on this host (one owned by another user counts as alive)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_temporaries(path: str | os.PathLike) -> list[Path]:
    """Delete the temporaries of ``path`` left by dead writers on this host; returns what was removed.

    Recognises the names :func:`atomic_file` / :func:`atomic_dir` give and the older ``NAME.PID.tmp``.
    """
    path = Path(path)
    parent = path.parent
    if not parent.is_dir():
        return []
    name = re.escape(path.name)
    ours = re.compile(rf"^\.{name}\.(?P<host>[^~/]+)~(?P<pid>\d+)\.[^.]+\.tmp.*$")
    older = re.compile(rf"^{name}\.(?P<pid>\d+)\.tmp$")
    host = _host()
    removed = []
    for entry in parent.iterdir():
        m = ours.match(entry.name) or older.match(entry.name)
        if m is None:
            continue
        if m.groupdict().get("host", host) != host or pid_alive(int(m["pid"])):
            continue
        with contextlib.suppress(OSError):
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()
            removed.append(entry)
    return removed


_FULL = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)


def is_no_space(exc: BaseException) -> bool:
    """Whether ``exc`` says the disk, a quota or the file-size limit is full (HDF5 reports it only in its text,
    sometimes as a RuntimeError)."""
    if isinstance(exc, NoSpaceError):
        return True
    if not isinstance(exc, (OSError, RuntimeError)):
        return False
    return getattr(exc, "errno", None) in _FULL or any(f"errno = {e}," in str(exc) for e in _FULL)


@contextlib.contextmanager
def _collect_write_failures() -> Iterator[list]:
    """Collect (and keep off stderr) the no-space errors raised where Python cannot propagate them.

    HDF5 meets a full disk mostly while h5py frees an object (flushing its metadata), where the error
    becomes an "Exception ignored" print and the writer carries on; the list tells the caller it failed.
    """
    seen: list[BaseException] = []
    unraisable, excepthook = sys.unraisablehook, sys.excepthook

    def on_unraisable(info):
        if info.exc_value is not None and is_no_space(info.exc_value):
            seen.append(info.exc_value)
        else:
            unraisable(info)

    def on_print(kind, value, tb):  # Cython prints such an error's traceback through sys.excepthook first
        if value is not None and is_no_space(value):
            seen.append(value)
        else:
            excepthook(kind, value, tb)

    sys.unraisablehook, sys.excepthook = on_unraisable, on_print
    try:
        yield seen
    finally:
        sys.unraisablehook, sys.excepthook = unraisable, excepthook


def _errno_text(exc: BaseException) -> str:
    code = getattr(exc, "errno", None)
    if code is None:
        code = next((e for e in _FULL if f"errno = {e}," in str(exc)), errno.ENOSPC)
    return os.strerror(code)


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike, suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path for ``path``; on success it replaces ``path``, on failure it is removed.

    ``suffix`` ends the temporary name, for writers that pick a format by extension (``".vtu"``).
    A full disk (or quota, or file-size limit) raises :class:`NoSpaceError` naming ``path``, also when
    the writer (HDF5) only reported it where it could not raise; the earlier ``path``, if any, is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=_prefix(path), suffix=".tmp" + suffix)
    os.close(fd)
    with _collect_write_failures() as failures:
        try:
            yield Path(tmp)
            if failures:
                raise failures[0]
            _plain_mode(tmp, directory=False)
            os.replace(tmp, path)
        except BaseException as exc:
            with contextlib.suppress(OSError):
                os.remove(tmp)
            if (failures or is_no_space(exc)) and not isinstance(exc, NoSpaceError):
                raise NoSpaceError(f"no space left to write {path} ({_errno_text(failures[0] if failures else exc)}); "
                                   "nothing was written and any earlier file is kept: free some space and rerun") from exc
            raise


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike) -> Iterator[Path]:
    """Yield an empty temporary directory that becomes ``path`` on success (removed on failure).

    ``path`` must not exist or be an empty directory: a folder of someone's files is never replaced.
    """
    path = Path(path)
    if path.exists():
        if not path.is_dir():
            raise FluidmanipError(f"{path} exists and is not a folder; choose another --out")
        if any(path.iterdir()):
            raise FluidmanipError(f"{path} exists and is not empty; choose another --out or remove it")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=_prefix(path), suffix=".tmp"))
    try:
        yield tmp
        _plain_mode(tmp, directory=True)
        if path.exists():
            path.rmdir()  # empty, checked above
        os.replace(tmp, path)
    except BaseException as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        if is_no_space(exc) and not isinstance(exc, NoSpaceError):
            raise NoSpaceError(f"no space left to write {path} ({_errno_text(exc)}); "
                               "nothing was written: free some space and rerun") from exc
        raise


def free_bytes(directory: str | os.PathLike) -> int:
    """Bytes a new file in ``directory`` may grow to: the free disk space, capped by this process's file-size limit."""
    directory = Path(directory)
    while not directory.exists() and directory != directory.parent:
        directory = directory.parent
    free = shutil.disk_usage(directory).free
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
        if soft != resource.RLIM_INFINITY:
            free = min(free, soft)
    except (ImportError, OSError, ValueError):
        pass
    return int(free)


def require_space(path: str | os.PathLike, nbytes: int, what: str) -> None:
    """Raise :class:`NoSpaceError` before writing ``path`` when it would need more than the room there.

    ``nbytes`` is an upper bound of the file's size (data uncompressed): an HDF5 library that meets a full disk
    in the middle of a write may crash the process, so a write that cannot fit is not begun.
    """
    path = Path(path)
    room = free_bytes(path.parent)
    if nbytes > room:
        raise NoSpaceError(f"{what} {path} needs up to {nbytes / 1e6:.1f} MB, but only {room / 1e6:.1f} MB can be "
                           f"written in {path.parent}; free some space or choose another --out")
