"""Start-up: a package's public names load on first use (rfemb._lazy), so importing rfemb, its model layer or its
file layer loads neither Numba nor SciPy's linear algebra (together ~0.3 s of a command's start), and neither does
`rfemb check`, which reads and validates a model file and builds its partitioned system."""

from __future__ import annotations

import subprocess
import sys

import pytest

import rfemb
from rfemb import _lazy

PROBE = """
import sys
import rfemb
import rfemb.io
from rfemb.model import TreeBuilder
heavy = sorted(m for m in ("numba", "scipy.linalg", "rfemb.dynamics._compiled") if m in sys.modules)
print(",".join(heavy))
"""


def test_importing_rfemb_loads_no_kernels_and_no_scipy_linalg():
    out = subprocess.run([sys.executable, "-c", PROBE], check=True, capture_output=True, text=True).stdout
    assert out.strip() == ""  # the names of the heavy modules imported, if any


CHECK = """
import sys
from rfemb.cli import main
assert main(["check", "planar", "--json"]) == 0
heavy = sorted(m for m in ("numba", "scipy.linalg", "rfemb.dynamics._compiled") if m in sys.modules)
print(",".join(heavy), file=sys.stderr)
"""


def test_rfemb_check_loads_no_kernels_and_no_scipy_linalg():
    err = subprocess.run([sys.executable, "-c", CHECK], check=True, capture_output=True, text=True).stderr
    assert err.strip() == ""


def test_a_lazy_name_is_the_module_attribute_and_is_then_cached():
    from rfemb.analysis._sweep import braking_sweep

    assert rfemb.analysis.braking_sweep is braking_sweep
    assert "braking_sweep" in vars(rfemb.analysis)  # later lookups bypass the module __getattr__
    assert "braking_sweep" in dir(rfemb.analysis)


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="rfemb.analysis.*no_such_name"):
        _ = rfemb.analysis.no_such_name


def test_the_exports_are_read_from_the_type_checking_block(tmp_path):
    init = tmp_path / "__init__.py"
    init.write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from pkg._a import Thing as Thing\n")
    assert _lazy._exports(str(init)) == {"Thing": ("pkg._a", "Thing")}
