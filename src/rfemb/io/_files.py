"""Atomic file writes: every file rfemb writes (results, tables, figures, MJCF) goes
through :func:`atomic_path`, so a failed or killed run leaves the previous file intact."""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator
from pathlib import Path

__all__ = ["atomic_path", "atomic_write"]


@contextlib.contextmanager
def atomic_path(path) -> Iterator[Path]:
    """A new empty temporary file next to `path`, with the same suffix, that replaces `path`
    only if the block succeeds.

    Write the file under the yielded name (np.savez, h5py.File, open...) and close it
    inside the block; on success it is fsynced and renamed over `path` (``os.replace``, atomic
    on one file system); on any exception it is removed and `path` is left as it was.
    The new file's permissions follow the umask, as for a file opened normally.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(8)}.tmp{path.suffix}")
    os.close(os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))
    try:
        yield tmp
        _fsync(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDWR)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_write(path, mode: str = "w"):
    """An open file (text ``"w"`` or binary ``"wb"``) in :func:`atomic_path`'s temporary
    file; it replaces `path` only if the block succeeds.

    Args:
      path: the file to write.
      mode: ``"w"`` or ``"wb"``.
    """
    with atomic_path(path) as tmp, open(tmp, mode) as fh:
        yield fh
