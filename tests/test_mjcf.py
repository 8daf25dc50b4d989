"""rfemb.io._mjcf: the exported MJCF loaded in MuJoCo equals rfemb's model.

At random states MuJoCo's mass matrix (``mj_fullM``), bias forces (``qfrc_bias``: gravity
and Coriolis/centrifugal, rfemb's F), passive forces (``qfrc_passive``: the joint
spring-dampers, rfemb's Q = -k (q - rest) - c q') and site positions must equal rfemb's:
both scenarios, the classical-RFE planar beam (prismatic joints, chains of massless
connectors) and random branching trees with prismatic joints, massless connectors and
frames. Tolerance RTOL = 1e-10: MuJoCo's algorithms (CRB and RNE in its own body frames,
inertias re-diagonalised by its compiler) are independent of rfemb's Jacobian tables, so
agreement is round-off (measured ≤ 5e-15 on these cases); a wrong axis, offset,
sign or merged joint order gives errors of order one.
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from conftest import assert_one_line_error, random_tree
from rfemb import ModelError
from rfemb.cli import main
from rfemb.dynamics import frame_position, mass_matrix_and_bias
from rfemb.io import exported_model, to_mjcf, write_mjcf
from rfemb.io._mjcf import MAX_NESTING, TINY_INERTIA, TINY_MASS, default_timestep
from rfemb.io._pinocchio import depth_first_order
from rfemb.model import TreeBuilder
from rfemb.paper import planar

RTOL = 1e-10
STATES = 20

# 1e-9 kg stand-ins on bodies at ≲ 3 m from the joints change M by ≲ 1e-8 on entries of
# order one (and a 1e-14 kg·m² inertia by far less): 1e-7 bounds their effect on these trees.
STANDIN_RTOL = 1e-7


def rel(got, ref) -> float:
    """max |got - ref| / max |ref|."""
    return float(np.abs(np.asarray(got) - ref).max() / max(np.abs(ref).max(), 1e-300))


def load(model, **options):
    """(MjModel, MjData, order): MuJoCo's dof k is rfemb joint order[k], found by name."""
    mj = mujoco.MjModel.from_xml_string(to_mjcf(model, **options))
    order = np.array([model.names.index(mj.joint(k).name) for k in range(mj.njnt)])
    return mj, mujoco.MjData(mj), order


def random_states(model, rng, count=STATES):
    for _ in range(count):
        yield rng.uniform(-1.0, 1.0, model.n), rng.uniform(-2.0, 2.0, model.n)


def mujoco_errors(model, reference, rng, **options) -> dict:
    """Largest relative errors of MuJoCo (MJCF of `model`) against rfemb's `reference`."""
    mj, d, order = load(model, **options)
    assert mj.nv == model.n
    M_mj = np.zeros((mj.nv, mj.nv))
    err = dict.fromkeys(("M", "bias", "passive", "sites"), 0.0)
    for q, qd in random_states(model, rng):
        d.qpos[:], d.qvel[:] = q[order], qd[order]
        mujoco.mj_forward(mj, d)
        mujoco.mj_fullM(mj, d, M_mj)
        M, F = mass_matrix_and_bias(reference, q, qd)
        err["M"] = max(err["M"], rel(M_mj, M[np.ix_(order, order)]))
        err["bias"] = max(err["bias"], rel(d.qfrc_bias, F[order]))
        err["passive"] = max(err["passive"], rel(d.qfrc_passive, reference.spring_damper_forces(q, qd)[order]))
        for k in range(mj.nsite):
            name = mj.site(k).name
            err["sites"] = max(err["sites"], rel(d.site(name).xpos, frame_position(reference, q, name)))
    return err


def assert_equal_dynamics(model, reference, rng, what, **options):
    err = mujoco_errors(model, reference, rng, **options)
    assert max(err.values()) <= RTOL, f"{what}: {err}"


def with_frames_and_rest(model, rng, frames=3):
    """`model` with random spring rest positions and `frames` frames on random bodies."""
    bodies = rng.integers(0, model.n, frames)
    return dataclasses.replace(
        model,
        rest=rng.normal(size=model.n),
        frames={f"f{k}": (int(b), rng.normal(size=3) * 0.3) for k, b in enumerate(bodies)},
    )


def n_bodies(text: str) -> int:
    return sum(1 for _ in ET.fromstring(text).iter("body"))


# --------------------------------------------------------------------------------------
# dynamics and sites against rfemb
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("label", ["planar", "spatial", "classical"])
def test_scenarios_equal_rfemb(label, planar_scenario, spatial_scenario, rng):
    scenario = {"planar": planar_scenario, "spatial": spatial_scenario, "classical": planar(rfe="classical")}[label]
    model = scenario.model
    assert exported_model(model).mass.tolist() == model.mass.tolist()  # connectors merged: no stand-in
    assert_equal_dynamics(model, model, rng, label)
    assert f'<site name="{scenario.tip_frame}"' in to_mjcf(model)


@pytest.mark.parametrize("seed", range(6))
def test_random_trees_equal_rfemb(seed):
    rng = np.random.default_rng(seed)
    model = with_frames_and_rest(random_tree(rng, 10, prismatic=0.4, massless=0.4), rng)
    # against the model the file represents exactly (stand-ins for massless bodies that
    # carry a frame or branch), then the stand-ins' effect against the true model
    assert_equal_dynamics(model, exported_model(model), rng, f"tree {seed}")
    err = mujoco_errors(model, model, rng)
    assert err["M"] <= STANDIN_RTOL and err["bias"] <= STANDIN_RTOL, f"tree {seed} vs true model: {err}"
    assert err["passive"] <= RTOL and err["sites"] <= RTOL


def test_random_trees_cover_merges_and_standins():
    """The trees above do exercise both ways of exporting massless bodies; without sites,
    framed connectors merge too."""
    merged = standins = standins_without_sites = 0
    for seed in range(6):
        rng = np.random.default_rng(seed)
        model = with_frames_and_rest(random_tree(rng, 10, prismatic=0.4, massless=0.4), rng)
        merged += model.n - n_bodies(to_mjcf(model))
        standins += int((exported_model(model).mass != model.mass).sum())
        standins_without_sites += int((exported_model(model, sites=()).mass != model.mass).sum())
        assert_equal_dynamics(model, exported_model(model, sites=()), rng, f"tree {seed}, no sites", sites=())
    assert merged > 0 and standins > standins_without_sites


def test_one_mujoco_body_per_rfemb_body_with_tiny(spatial_scenario, rng):
    model = spatial_scenario.model
    assert n_bodies(to_mjcf(model, massless="tiny")) == model.n
    tiny = exported_model(model, massless="tiny")
    assert set(tiny.mass[model.mass == 0.0]) == {TINY_MASS}
    assert_equal_dynamics(model, tiny, rng, "spatial, tiny", massless="tiny")


def test_point_mass_and_thin_rod_get_standin_inertia(rng):
    b = TreeBuilder(gravity=(0.0, -9.81, 0.0))
    b.revolute("a", parent=None, axis="z", stiffness=5.0)
    b.add_mass("a", mass=1.0, com=(0.3, 0.0, 0.0))  # point mass: zero inertia
    b.prismatic("s", parent="a", axis="x", origin=(0.5, 0.0, 0.0), stiffness=50.0, damping=0.1)
    b.add_mass("s", mass=0.5, inertia=np.diag([0.0, 1e-3, 1e-3]))  # thin rod: no lengthwise moment
    model = b.compile()
    exported = exported_model(model)
    # TINY_INERTIA added to both (the rod's 1e-3 moments lose eps·1e-3 ≈ 2e-19 to rounding)
    np.testing.assert_allclose(
        exported.inertia - model.inertia, np.broadcast_to(TINY_INERTIA * np.eye(3), (2, 3, 3)), rtol=0, atol=1e-18
    )
    assert_equal_dynamics(model, exported, rng, "point mass + rod")


def test_sites_option_and_joint_order(spatial_scenario):
    model = spatial_scenario.model
    mj, _, order = load(model, sites=())
    assert mj.nsite == 0
    assert order.tolist() == depth_first_order(model).tolist()  # MuJoCo's dofs in depth-first order
    assert load(model)[0].nsite == 1 and load(model, sites=["tip"])[0].site("tip").id == 0


# --------------------------------------------------------------------------------------
# options: drives, keyframe, timestep, header
# --------------------------------------------------------------------------------------
def test_actuators_track_with_ctrl_kp_qref_plus_kv_qdref(planar_scenario, rng):
    model, driven, kp, kv = planar_scenario.model, [0, 1, 2], 1e5, 1e2
    mj, d, order = load(model, driven=driven, kp=kp, kv=kv)
    assert [mj.actuator(k).name for k in range(mj.nu)] == [model.names[j] for j in driven]
    q, qd = next(random_states(model, rng))
    q_ref, qd_ref = rng.normal(size=3), rng.normal(size=3)
    d.qpos[:], d.qvel[:], d.ctrl[:] = q[order], qd[order], kp * q_ref + kv * qd_ref
    mujoco.mj_forward(mj, d)
    dof = [list(order).index(j) for j in driven]
    expected = kp * (q_ref - q[driven]) + kv * (qd_ref - qd[driven])
    assert rel(d.qfrc_actuator[dof], expected) <= 1e-14


def test_keyframe_holds_the_initial_state(spatial_scenario, rng):
    model = spatial_scenario.model
    q, qd = next(random_states(model, rng))
    mj, d, order = load(model, driven=("joint1", 2), kp=10.0, kv=2.0, initial=(q, qd))
    mujoco.mj_resetDataKeyframe(mj, d, mj.key("initial").id)
    assert d.qpos.tolist() == q[order].tolist() and d.qvel.tolist() == qd[order].tolist()
    assert d.ctrl.tolist() == (10.0 * q[[0, 2]] + 2.0 * qd[[0, 2]]).tolist()


def test_timestep_gravity_and_integrator(planar_scenario):
    model = planar_scenario.model
    mj, _, _ = load(model, integrator="RK4", timestep=2e-4)
    assert mj.opt.timestep == 2e-4 and mj.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert mj.opt.gravity.tolist() == model.gravity.tolist()
    # automatic: 1/ω_max of the SDE springs, ω_max ≈ 19,900 rad/s for the planar beam
    assert load(model)[0].opt.timestep == default_timestep(model) == pytest.approx(1 / 19901.5, rel=1e-4)


def test_header_says_what_the_file_is(spatial_scenario):
    text = to_mjcf(spatial_scenario.model, name="spatial robot")
    header = text.split("-->")[0]
    assert 'model="spatial robot"' in text
    assert "rfemb" in header and "Prescribed drives are not exported" in header
    assert "merged" in header and "beam.sde1a" in header
    assert "--" not in header.split("<!--", 1)[1]


def test_names_are_escaped(rng):
    b = TreeBuilder()
    b.revolute('a"<&b', parent=None, axis="x", stiffness=1.0)
    b.add_mass(0, mass=1.0, inertia=0.1 * np.eye(3))
    b.add_frame("x--y", 0, (0.1, 0.2, 0.3))
    model = b.compile()
    mj, _, _ = load(model)
    assert mj.joint(0).name == 'a"<&b' and mj.site(0).name == "x--y"


# --------------------------------------------------------------------------------------
# validation and writing
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "options,fragment",
    [
        ({"timestep": -1e-4}, "timestep"),
        ({"timestep": float("nan")}, "timestep"),
        ({"timestep": True}, "timestep"),
        ({"integrator": "RK5"}, "integrator"),
        ({"sites": "tip"}, "sites"),
        ({"sites": ["nope"]}, "unknown frame"),
        ({"driven": ["nope"]}, "unknown joint"),
        ({"driven": [0, "joint1"]}, "twice"),
        ({"kp": 0.0}, "kp"),
        ({"kv": -1.0}, "kv"),
        ({"initial": (np.zeros(3), np.zeros(3))}, "shape"),
        ({"initial": np.zeros(21)}, "initial"),
        ({"massless": "drop"}, "massless"),
        ({"name": ""}, "name"),
    ],
)
def test_bad_options_raise_model_error(spatial_scenario, options, fragment):
    with pytest.raises(ModelError, match=fragment):
        to_mjcf(spatial_scenario.model, **options)


@pytest.mark.parametrize("fn", [to_mjcf, exported_model, default_timestep])
def test_non_model_raises_model_error(fn, spatial_scenario):
    with pytest.raises(ModelError, match="rfemb Model"):
        fn(spatial_scenario)


def test_write_mjcf_is_atomic(tmp_path, planar_scenario):
    path = tmp_path / "planar.xml"
    text = write_mjcf(planar_scenario.model, path, driven=[0])
    assert path.read_text() == text and mujoco.MjModel.from_xml_path(str(path)).nu == 1
    with pytest.raises(ModelError):
        write_mjcf(planar_scenario.model, path, kp=-1.0)
    with pytest.raises(OSError):
        write_mjcf(planar_scenario.model, tmp_path)
    assert path.read_text() == text and [p.name for p in tmp_path.iterdir()] == ["planar.xml"]


# --------------------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------------------
def test_cli_export_writes_a_loadable_file(tmp_path, capsys):
    path = tmp_path / "spatial.xml"
    assert main(["export", "spatial", "--mjcf", str(path), "--damping", "3"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1 and "12 bodies, 21 joints" in out[0] and "1 site (tip)" in out[0], out
    mj = mujoco.MjModel.from_xml_path(str(path))
    sde = mj.joint("beam.sde1a").id
    assert mj.dof_damping[mj.jnt_dofadr[sde]] == 3.0 and mj.nu == 5 and mj.nkey == 1


@pytest.mark.parametrize("target,fragment", [("dir", "is a directory"), ("missing/x.xml", "does not exist")])
def test_cli_bad_output_is_one_line_error(tmp_path, capsys, target, fragment):
    path = tmp_path if target == "dir" else tmp_path / target
    assert_one_line_error(["export", "planar", "--mjcf", str(path)], fragment, capsys)


def test_cli_needs_mjcf_and_a_known_model(tmp_path, capsys):
    assert_one_line_error(["export", "planar"], "--mjcf", capsys)
    assert_one_line_error(["export", "circular", "--mjcf", str(tmp_path / "x.xml")], "unknown model", capsys)


def _chain(n):
    b = TreeBuilder()
    for i in range(n):
        b.revolute(f"j{i}", parent=i - 1 if i else None, axis="z", origin=(0.01, 0.0, 0.0), stiffness=1.0)
        b.add_mass(i, mass=0.1, inertia=1e-4 * np.eye(3))
    return b.compile()


def test_nesting_limit_of_mujoco_xml():
    assert mujoco.MjModel.from_xml_string(to_mjcf(_chain(MAX_NESTING), timestep=1e-3)).nbody == MAX_NESTING + 1
    with pytest.raises(ModelError, match=f"nests {MAX_NESTING + 1} MuJoCo bodies"):
        to_mjcf(_chain(MAX_NESTING + 1), timestep=1e-3)


THIN_ROD_MODEL = """
format = 1
gravity = [0.0, -9.81, 0.0]
[[joints]]
name = "shoulder"
type = "revolute"
axis = "z"
mass = 2.0
com = [0.05, 0.0, 0.0]
inertia = { transverse = 0.004, axial = 0.001, axis = "x" }
[[beams]]
parent = "shoulder"
origin = [0.1, 0.0, 0.0]
length = 0.8
sections = 8
E = 7.0e10
density = 2700.0
diameter = 0.015
damping = { per_sde = 0.1 }
[braking]
time = 0.3
equivalent_time = 1.0
[[drives]]
joint = "shoulder"
type = "braking"
speed = 1.0
"""


@pytest.mark.parametrize("source", ["planar", "spatial", "gantry", "thin-rod"])
def test_model_files_against_the_true_model(source, tmp_path, rng):
    """Models from files, URDF robots and thin-rod beams (zero lengthwise inertia, so every
    RFE gets a 1e-14 kg·m² stand-in) agree with the model itself, not only with the
    exported one, to RTOL (measured: thin-rod M 2e-12, gantry bias 5.8e-14)."""
    from rfemb.io import load_scenario

    if source == "thin-rod":
        (tmp_path / "rod.toml").write_text(THIN_ROD_MODEL)
        source = tmp_path / "rod.toml"
    model = load_scenario(source).model
    err = mujoco_errors(model, model, rng)
    assert max(err.values()) <= RTOL, err
