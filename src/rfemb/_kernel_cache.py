"""Numba's on-disk kernel cache, kept consistent with the sources it was compiled from.

Numba (``cache=True``) stores each compiled function beside its module, in ``__pycache__``,
and trusts an entry as long as *that function's own file* is unchanged. A kernel that calls a
kernel of another module keeps a compiled copy of the callee, so after the callee's module
changes (an edit, a new rfemb version installed over an old one) the caller's entry would
silently run the old callee — or crash on a changed workspace layout.

:func:`check` closes that gap: it digests the sources of every package that holds kernels
(:data:`KERNEL_PACKAGES`) and, when the digest differs from the one stamped in the cache
directory, deletes that directory's cached kernels before any is loaded. Cost: reading the
packages' sources once per process, well under a millisecond. ``tests/test_kernel_cache.py``
checks that every module using Numba lives in one of these packages.
"""

from __future__ import annotations

import hashlib
import os
import pathlib

__all__ = ["KERNEL_PACKAGES", "STAMP", "check", "sources_digest"]

KERNEL_PACKAGES = ("dynamics", "integrate", "analysis")
"""The subpackages of rfemb whose modules define compiled (Numba) kernels."""
STAMP = "rfemb-kernels.sha1"
"""Name of the digest file written beside the cached kernels."""

_ROOT = pathlib.Path(__file__).resolve().parent


def sources_digest(root: pathlib.Path = _ROOT) -> str:
    """The SHA-1 hex digest of the sources of :data:`KERNEL_PACKAGES` under `root`.

    Args:
      root: the rfemb package directory.
    """
    digest = hashlib.sha1()
    for package in KERNEL_PACKAGES:
        for path in sorted((root / package).glob("*.py")):
            digest.update(path.name.encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


def _cache_dirs(root: pathlib.Path) -> list[pathlib.Path]:
    """The directories where Numba keeps the kernels of :data:`KERNEL_PACKAGES`.

    Args:
      root: the rfemb package directory.
    """
    custom = os.environ.get("NUMBA_CACHE_DIR")
    if custom:  # Numba mirrors the source tree below it
        base = pathlib.Path(custom) / root.resolve().relative_to(root.resolve().anchor)
        return [base / package for package in KERNEL_PACKAGES]
    return [root / package / "__pycache__" for package in KERNEL_PACKAGES]


def check(root: pathlib.Path = _ROOT) -> None:
    """Delete cached kernels compiled from other sources than the present ones.

    Args:
      root: the rfemb package directory.
    """
    digest = sources_digest(root)
    for directory in _cache_dirs(root):
        stamp = directory / STAMP
        try:
            if stamp.read_text() == digest:
                continue
        except OSError:  # no stamp yet, or no cache directory
            pass
        try:
            for entry in directory.glob("*.nb[ic]"):
                entry.unlink(missing_ok=True)
            directory.mkdir(parents=True, exist_ok=True)
            stamp.write_text(digest)
        except OSError:  # a read-only install: Numba then caches elsewhere or not at all
            continue
