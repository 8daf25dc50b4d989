"""One inertia rule for every entry point: the builder, model files and URDF accept and refuse
the same tensors (rfemb._validate.inertia_problem), and the shared number validator."""

from __future__ import annotations

import numpy as np
import pytest

import rfemb
from rfemb._validate import INERTIA_RTOL, _gershgorin_valid, inertia_problem, number
from rfemb.io import add_urdf, load_scenario

ROD = np.diag([1e-3, 1e-3, 0.0])  # a thin rod about z: its axial moment is zero
TENSORS = {
    "sphere": (np.eye(3) * 1e-3, True),
    "thin rod": (ROD, True),
    "rotated rod": (np.array([[5e-4, 5e-4, 0.0], [5e-4, 5e-4, 0.0], [0.0, 0.0, 1e-3]]), True),
    "negative moment": (np.diag([1e-3, 1e-3, -1e-4]), False),
    "triangle": (np.diag([1e-3, 1e-3, 3e-3]), False),
    "not symmetric": (np.array([[1e-3, 1e-4, 0.0], [0.0, 1e-3, 0.0], [0.0, 0.0, 1e-3]]), False),
}
URDF = """<?xml version="1.0"?>
<robot name="r"><link name="base"/>
  <link name="arm"><inertial><mass value="1.0"/>
    <inertia ixx="{0[0][0]!r}" ixy="{0[0][1]!r}" ixz="{0[0][2]!r}"
             iyy="{0[1][1]!r}" iyz="{0[1][2]!r}" izz="{0[2][2]!r}"/>
  </inertial></link>
  <joint name="j" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>
"""


def _accepted(make) -> bool:
    try:
        make()
    except rfemb.ModelError:
        return False
    return True


@pytest.mark.parametrize("name", TENSORS)
def test_builder_model_file_and_urdf_share_the_rule(name, tmp_path):
    tensor, valid = TENSORS[name]
    assert (inertia_problem(1.0, tensor) is None) == valid

    def builder():
        b = rfemb.model.TreeBuilder()
        b.add_mass(b.revolute("j", parent=None, axis="z"), mass=1.0, inertia=tensor)

    path = tmp_path / "r.urdf"
    path.write_text(URDF.format(tensor.tolist()))
    readers = {"builder": builder}
    if np.allclose(tensor, tensor.T):  # URDF and [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] only write symmetric tensors
        readers["urdf"] = lambda: add_urdf(rfemb.model.TreeBuilder(), path)
        six = [tensor[0, 0], tensor[1, 1], tensor[2, 2], tensor[0, 1], tensor[0, 2], tensor[1, 2]]
        readers["model file"] = lambda: load_scenario("planar", {"joints[0].inertia": six})
    readers["model file 3x3"] = lambda: load_scenario("planar", {"joints[0].inertia": tensor.tolist()})
    assert {k: _accepted(f) for k, f in readers.items()} == dict.fromkeys(readers, valid)


def test_gershgorin_shortcut_accepts_only_what_the_eigenvalues_accept():
    # inertia_problem skips the eigenvalues when Gershgorin's discs already prove the rule; the
    # shortcut must never accept a tensor that the eigenvalues refuse. Random symmetric tensors,
    # rotated ones and diagonal ones close to both edges (zero moment, I1 + I2 = I3).
    rng = np.random.default_rng(7)
    tensors = [np.diag(rng.permutation([0.0, 1.0, 1.0])), np.diag([0.5, 0.5, 1.0])]
    for _ in range(2000):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        d = rng.uniform(0.0, 1.0, 3)
        d[2] = d[0] + d[1] + rng.normal() * 10.0 ** rng.integers(-12, -1)
        tensors += [rng.normal(size=(3, 3)) * 0.1 + np.eye(3), q @ np.diag(d) @ q.T, np.diag(d)]
    shortcut = 0
    for t in tensors:
        s = 0.5 * (t + t.T) / np.abs(t).max()
        if _gershgorin_valid(s[0, 0], s[0, 1], s[0, 2], s[1, 1], s[1, 2], s[2, 2]):
            shortcut += 1
            a, b, c = np.linalg.eigvalsh(s)
            assert a >= -INERTIA_RTOL and a + b >= c - INERTIA_RTOL
    assert shortcut > 100  # the diagonal tensors that obey the rule take it


def test_massless_body_has_no_inertia():
    assert inertia_problem(0.0, np.zeros((3, 3))) is None
    assert "mass 0" in inertia_problem(0.0, ROD)
    b = rfemb.model.TreeBuilder()
    with pytest.raises(rfemb.ModelError, match="expected a zero tensor"):
        b.add_mass(b.revolute("j", parent=None, axis="z"), mass=0.0, inertia=ROD)


@pytest.mark.parametrize("value", [True, "1.0", None, float("nan"), float("inf"), 0.0, -1.0])
def test_number_refuses_with_its_name_and_place(value):
    with pytest.raises(rfemb.ModelError, match=r"^add_beam: `length` must be a finite number > 0, got "):
        number("length", value, where="add_beam", low=0.0, strict=True)


def test_number_bounds():
    assert number("x", 2, low=0.0, high=2.0) == 2.0
    with pytest.raises(rfemb.ModelError, match="≥ 0 and ≤ 2"):
        number("x", 2.5, low=0.0, high=2.0)
