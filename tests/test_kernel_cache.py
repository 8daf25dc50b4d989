"""Numba's kernel cache follows the sources (rfemb._kernel_cache).

Numba trusts a cached kernel while its own file is unchanged, even when a kernel it calls in
another module changed; rfemb stamps the cache with a digest of every kernel package's
sources and clears it when they differ.
"""

from __future__ import annotations

import pathlib
import shutil

import rfemb
from rfemb import _kernel_cache

ROOT = pathlib.Path(rfemb.__file__).resolve().parent


def _tree(tmp_path) -> pathlib.Path:
    """A copy of the kernel packages' sources with one stale cached kernel each."""
    root = tmp_path / "rfemb"
    for package in _kernel_cache.KERNEL_PACKAGES:
        (root / package / "__pycache__").mkdir(parents=True)
        for source in (ROOT / package).glob("*.py"):
            shutil.copy(source, root / package / source.name)
        (root / package / "__pycache__" / "_x.f-1.py311.nbi").write_bytes(b"index")
        (root / package / "__pycache__" / "_x.f-1.py311.1.nbc").write_bytes(b"code")
        (root / package / "__pycache__" / "_x.cpython-311.pyc").write_bytes(b"bytecode")
    return root


def test_a_changed_source_clears_the_cached_kernels_once(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    root = _tree(tmp_path)
    _kernel_cache.check(root)  # no stamp: the entries cannot be trusted
    cache = root / "integrate" / "__pycache__"
    assert sorted(p.name for p in cache.iterdir()) == ["_x.cpython-311.pyc", _kernel_cache.STAMP]
    (cache / "_x.f-1.py311.nbi").write_bytes(b"index")  # compiled from the present sources
    _kernel_cache.check(root)
    assert (cache / "_x.f-1.py311.nbi").exists()
    with open(root / "dynamics" / "_compiled.py", "a") as source:  # a callee changes
        source.write("\n# changed\n")
    _kernel_cache.check(root)
    assert not (cache / "_x.f-1.py311.nbi").exists()
    assert (cache / _kernel_cache.STAMP).read_text() == _kernel_cache.sources_digest(root)


def test_numba_cache_dir_is_followed(tmp_path, monkeypatch):
    root = _tree(tmp_path)
    custom = tmp_path / "numba-cache"
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(custom))
    mirrored = custom / root.relative_to(root.anchor) / "dynamics"
    mirrored.mkdir(parents=True)
    (mirrored / "_compiled.f-1.py311.nbi").write_bytes(b"index")
    _kernel_cache.check(root)
    assert not (mirrored / "_compiled.f-1.py311.nbi").exists()
    assert (mirrored / _kernel_cache.STAMP).read_text() == _kernel_cache.sources_digest(root)


def test_every_module_using_numba_is_in_a_guarded_package():
    users = {p.relative_to(ROOT).parts[0] for p in ROOT.rglob("*.py") if "numba" in p.read_text()}
    users.discard("_kernel_cache.py")
    assert users <= set(_kernel_cache.KERNEL_PACKAGES)
