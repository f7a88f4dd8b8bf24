"""Writes that leave either the finished result or nothing: a temporary name, then a rename.

:func:`atomic_file` yields a temporary path beside the destination (same directory, so the final
:func:`os.replace` is atomic on POSIX file systems) and renames it onto the destination only when
the block finishes without an exception; otherwise the temporary file is removed. The result gets
the permissions a plain ``open`` would give it (``0666`` less the umask), not the temporary's ``0600``.
:func:`atomic_dir` does the same for a directory of many files (a per-frame export): the files are
written into a hidden sibling directory that is renamed to the destination at the end.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator

from fluidmanip.errors import FluidmanipError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _plain_mode(path: str | os.PathLike, directory: bool) -> None:
    # mkstemp / mkdtemp create private (0600 / 0700) entries; the result should carry the
    # permissions an ordinary open() or mkdir() would have given it.
    os.chmod(path, (0o777 if directory else 0o666) & ~_umask())


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike, suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path for ``path``; on success it replaces ``path``, on failure it is removed.

    ``suffix`` ends the temporary name, for writers that pick a format by extension (``".vtu"``).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp" + suffix)
    os.close(fd)
    try:
        yield Path(tmp)
        _plain_mode(tmp, directory=False)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.remove(tmp)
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
    tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp"))
    try:
        yield tmp
        _plain_mode(tmp, directory=True)
        if path.exists():
            path.rmdir()  # empty, checked above
        os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
