"""Output folders of the commands that write several files: checked before the work, created
after it, and their files replaced all together or not at all (docs/limits.md, "Files")."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

from rfemb.io import atomic_path

from ._common import InputError, output_directory

__all__ = ["check_directory", "all_or_none"]


def check_directory(path: Path) -> None:
    """InputError unless `path` is a writable directory or could be created as one; creates nothing."""
    if path.exists() and not path.is_dir():
        raise InputError(f"--out: {str(path)!r} exists and is not a directory")
    existing = next(p for p in (path, *path.absolute().parents) if p.exists())
    if not existing.is_dir() or not os.access(existing, os.W_OK | os.X_OK):
        raise InputError(f"--out: cannot create or write directory {str(path)!r} ({str(existing)!r} is not writable)")


@contextlib.contextmanager
def all_or_none(folder: Path, names) -> Iterator[dict[str, Path]]:
    """{name: temporary path} for the files `names` in `folder` (created if missing): written
    under these names inside the block, they replace the files together when it succeeds;
    when it fails every temporary file is removed and the folder's files are left as they were.
    """
    output_directory(folder)
    with contextlib.ExitStack() as stack:
        yield {name: stack.enter_context(atomic_path(folder / name)) for name in names}
