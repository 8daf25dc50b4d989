"""URDF robots (rfemb.io.add_urdf) checked against Pinocchio's own URDF parser.

* Dynamics: M(q) and F(q, q') of the loaded rfemb model against Pinocchio's CRBA and
  nonLinearEffects on the same file (pin.buildModelFromUrdf, same gravity), joints matched
  by name, at 20 random states each: for the shipped gantry_arm and for generated URDFs
  with random rpy everywhere (joint and inertial frames), fixed joints inside chains,
  branching, prismatic and continuous joints, massless links and damping.
  F excludes the joint spring-dampers (they belong to Q, see
  rfemb.dynamics.mass_matrix_and_bias) as nonLinearEffects excludes Pinocchio's damping;
  the dampings are compared separately, and so is the total joint force with damping.
* Mounting: a robot on a moving rfemb body with an offset against one URDF holding the
  carrier and the robot; Pinocchio's root joint for a robot mounted at the carrier's origin.
* Placements: every link frame, a point on tool0 and the tip of an RFE beam clamped there
  against Pinocchio's frame placements (oMf); a body attached at tool0 against the same
  body added to Pinocchio at the tool0 frame.
* Round trip: rfemb.io.to_pinocchio of the loaded model against the URDF model.
* Every error path's message.

Error measure: ``rel(got, ref) = max|got - ref| / max|ref|`` (one scale per array, as in
test_dynamics). The two libraries parse the same decimal strings and differ only in the
order of floating-point operations (rpy composition, recursions vs. Jacobian tables):
round-off is ~1e-15 relative; the tolerance 1e-10 leaves a wide margin and still catches
any modelling error (a wrong frame rotation or lever arm shows up at ≥ 1e-3). The measured
worst errors are printed (``pytest -rP tests/test_urdf.py``).
"""

from __future__ import annotations

import hashlib

import numpy as np
import pinocchio as pin  # a declared test dependency (PyPI `pin`): fail loudly, never skip
import pytest

import rfemb
from conftest import random_inertia  # tests/ is on sys.path under pytest
from rfemb.dynamics import frame_position, mass_matrix_and_bias, orientations
from rfemb.io import add_urdf, shipped_robot, to_pinocchio
from rfemb.model import add_beam, beam_from_physics, rod_inertia

GANTRY = shipped_robot("gantry_arm")
GRAVITY = np.array([1.3, -2.1, -9.81])  # off-vertical, so that every frame rotation matters
PIN_RTOL = 1e-10
N_STATES = 20
KINDS = ("revolute", "continuous", "prismatic", "fixed")


def rel(got, ref) -> float:
    got, ref = np.asarray(got, dtype=float), np.asarray(ref, dtype=float)
    return float(np.abs(got - ref).max() / np.abs(ref).max())


# -- Pinocchio side ---------------------------------------------------------------------------


def pin_model(path, root_joint=None):
    pm = pin.buildModelFromUrdf(str(path)) if root_joint is None else pin.buildModelFromUrdf(str(path), root_joint)
    pm.gravity.linear = GRAVITY
    return pm


def velocity_index(pm, joints: dict[str, int], n: int) -> np.ndarray:
    """idx (n,): Pinocchio's velocity index of rfemb joint i (joints: pin name -> rfemb index)."""
    assert pm.nv == n == len(joints), (pm.nv, n, sorted(joints))
    idx = np.full(n, -1)
    for name, i in joints.items():
        idx[i] = pm.joints[pm.getJointId(name)].idx_v
    assert sorted(idx) == list(range(n))
    return idx


def pin_configuration(pm, joints: dict[str, int], q) -> np.ndarray:
    """Pinocchio's q for rfemb's q (continuous joints are (cos, sin) pairs there)."""
    qp = pin.neutral(pm)
    for name, i in joints.items():
        jm = pm.joints[pm.getJointId(name)]
        qp[jm.idx_q : jm.idx_q + jm.nq] = (np.cos(q[i]), np.sin(q[i])) if jm.nq == 2 else q[i]
    return qp


def pin_dynamics(pm, data, joints, q, qd, idx):
    """Pinocchio's (M, nle) for rfemb's (q, q'), in rfemb's joint order."""
    qp = pin_configuration(pm, joints, q)
    vp = np.zeros(pm.nv)
    vp[idx] = qd
    M = pin.crba(pm, data, qp)
    M = np.triu(M) + np.triu(M, 1).T
    return M[np.ix_(idx, idx)], pin.nonLinearEffects(pm, data, qp, vp)[idx]


def dynamics_errors(model, pm, joints, rng) -> dict[str, float]:
    """Worst relative errors of M, F and the damped joint force F - Q_sd over random states."""
    idx = velocity_index(pm, joints, model.n)
    np.testing.assert_array_equal(model.damping, pm.damping[idx])
    data, worst = pm.createData(), {"M": 0.0, "F": 0.0, "F+damping": 0.0}
    for _ in range(N_STATES):
        q, qd = rng.normal(size=(2, model.n))
        M, F = mass_matrix_and_bias(model, q, qd)
        M_ref, nle = pin_dynamics(pm, data, joints, q, qd, idx)
        errors = {
            "M": rel(M, M_ref),
            "F": rel(F, nle),
            "F+damping": rel(F - model.spring_damper_forces(q, qd), nle + pm.damping[idx] * qd),
        }
        worst = {k: max(worst[k], errors[k]) for k in worst}
    return worst


def assert_close(errors: dict[str, float], what: str) -> None:
    print(f"{what}: rel err " + ", ".join(f"{k} {v:.2e}" for k, v in errors.items()))
    assert max(errors.values()) <= PIN_RTOL, f"{what}: {errors}"


def load(path, **kw):
    builder = rfemb.model.TreeBuilder(gravity=GRAVITY)
    robot = add_urdf(builder, path, **kw)
    return builder, robot


# -- generated URDFs ------------------------------------------------------------------------


def numbers(values) -> str:
    return " ".join(repr(float(v)) for v in values)


def origin_xml(rng, scale: float) -> str:
    return f'<origin xyz="{numbers(rng.normal(size=3) * scale)}" rpy="{numbers(rng.uniform(-np.pi, np.pi, 3))}"/>'


def link_xml(rng, name: str, massless: bool) -> str:
    if massless:
        return f'<link name="{name}"/>'
    I = random_inertia(rng)
    tensor = " ".join(
        f'{k}="{float(I[i, j])!r}"'
        for k, (i, j) in {
            "ixx": (0, 0),
            "ixy": (0, 1),
            "ixz": (0, 2),
            "iyy": (1, 1),
            "iyz": (1, 2),
            "izz": (2, 2),
        }.items()
    )
    return (
        f'<link name="{name}"><inertial>{origin_xml(rng, 0.1)}<mass value="{rng.uniform(0.2, 3.0)!r}"/>'
        f"<inertia {tensor}/></inertial></link>"
    )


def joint_xml(rng, name: str, kind: str, parent: str, child: str) -> str:
    parts = [
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>',
        origin_xml(rng, 0.3),
    ]
    if kind != "fixed":
        axis = rng.normal(size=3)
        parts.append(f'<axis xyz="{numbers(axis / np.linalg.norm(axis))}"/>')
        if rng.random() < 0.7:
            parts.append(f'<dynamics damping="{rng.uniform(0.0, 2.0)!r}"/>')
    if kind in ("revolute", "prismatic"):
        parts.append('<limit lower="-3" upper="3" effort="10" velocity="5"/>')
    return "".join(parts) + "</joint>"


def random_robot(rng, n_links: int, tag: str = "") -> tuple[list[str], list, list]:
    """XML elements of a random URDF tree (links `{tag}l0..`, joints `{tag}j1..`): random
    parents (branching), every joint kind about equally often, random rpy everywhere,
    some massless inner links. Returns (elements, parents, kinds)."""
    parents = [None] + [int(rng.integers(0, i)) for i in range(1, n_links)]
    kinds = [None] + list(rng.permutation((KINDS * n_links)[: n_links - 1]))
    inner = {p for p in parents if p is not None}
    elements = [
        link_xml(rng, f"{tag}l{i}", massless=i in inner and i > 0 and rng.random() < 0.3) for i in range(n_links)
    ]
    elements += [joint_xml(rng, f"{tag}j{i}", kinds[i], f"{tag}l{parents[i]}", f"{tag}l{i}") for i in range(1, n_links)]
    return elements, parents, kinds


def write_urdf(path, elements) -> None:
    path.write_text('<?xml version="1.0"?>\n<robot name="generated">\n' + "\n".join(elements) + "\n</robot>\n")


def covers_every_feature(parents, kinds) -> bool:
    """Branching, a prismatic joint, and a fixed joint inside a chain (its child has children)."""
    children = [[i for i, p in enumerate(parents) if p == k] for k in range(len(parents))]
    return (
        any(len(c) > 1 for c in children)
        and "prismatic" in kinds
        and "continuous" in kinds
        and any(kinds[i] == "fixed" and children[i] for i in range(1, len(parents)))
    )


# -- dynamics against Pinocchio ---------------------------------------------------------------


def test_shipped_gantry_arm_matches_pinocchio(rng):
    builder, robot = load(GANTRY)
    model = builder.compile()
    assert list(robot.joints) == ["track_x", "shoulder_yaw", "shoulder_pitch", "elbow"]
    assert model.damping.tolist() == [40.0, 2.5, 2.5, 1.5]
    assert_close(dynamics_errors(model, pin_model(GANTRY), robot.joints, rng), "gantry_arm")


@pytest.mark.parametrize("seed", [1, 2, 4, 5])
def test_generated_urdfs_match_pinocchio(seed, tmp_path):
    rng = np.random.default_rng(seed)
    elements, parents, kinds = random_robot(rng, 11)
    assert covers_every_feature(parents, kinds)
    path = tmp_path / "generated.urdf"
    write_urdf(path, elements)
    builder, robot = load(path)
    assert set(robot.joints) == {f"j{i}" for i in range(1, 11) if kinds[i] != "fixed"}
    assert_close(dynamics_errors(builder.compile(), pin_model(path), robot.joints, rng), f"generated seed {seed}")


def test_mounted_on_a_moving_body_with_offset_matches_one_urdf(tmp_path, rng):
    """A carrier (revolute `mount`) with the robot `origin` away from its joint, against one
    URDF where the robot's root hangs on the carrier by a fixed joint at that offset."""
    robot_elements, _, _ = random_robot(np.random.default_rng(5), 9)
    mount_axis, mount_at, offset = np.array([0.6, -0.8, 0.0]), np.array([0.1, 0.2, 0.3]), np.array([0.4, -0.3, 0.2])
    carrier = (
        '<link name="ground"/>'
        f'<joint name="mount" type="continuous"><parent link="ground"/><child link="carrier"/>'
        f'<origin xyz="{numbers(mount_at)}"/><axis xyz="{numbers(mount_axis)}"/></joint>'
        '<link name="carrier"><inertial><mass value="2.0"/>'
        '<inertia ixx="0.02" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.04"/></inertial></link>'
        f'<joint name="carry" type="fixed"><parent link="carrier"/><child link="l0"/>'
        f'<origin xyz="{numbers(offset)}"/></joint>'
    )
    write_urdf(tmp_path / "robot.urdf", robot_elements)
    write_urdf(tmp_path / "carried.urdf", [carrier, *robot_elements])

    builder = rfemb.model.TreeBuilder(gravity=GRAVITY)
    mount = builder.revolute("mount", parent=None, axis=mount_axis, origin=mount_at)
    builder.add_mass(mount, mass=2.0, inertia=np.diag([0.02, 0.03, 0.04]))
    robot = add_urdf(builder, tmp_path / "robot.urdf", parent="mount", origin=offset, prefix="arm/")
    model = builder.compile()
    assert robot.links["l0"].body == mount and np.allclose(robot.links["l0"].position, offset)
    assert all(model.names[i] == "arm/" + name for name, i in robot.joints.items())
    joints = {"mount": mount, **robot.joints}
    assert_close(dynamics_errors(model, pin_model(tmp_path / "carried.urdf"), joints, rng), "mounted with offset")


def test_mounted_at_a_body_origin_matches_pinocchio_root_joint(rng):
    """parent=<a prismatic body>: the root link's mass merges into it, as in Pinocchio's
    buildModelFromUrdf(path, root_joint)."""
    axis = np.array([0.0, 0.6, 0.8])
    builder = rfemb.model.TreeBuilder(gravity=GRAVITY)
    rail = builder.prismatic("rail", parent=None, axis=axis, damping=0.0)
    robot = add_urdf(builder, GANTRY, parent=rail)
    model = builder.compile()
    assert robot.links["base_link"].body == rail and model.mass[rail] == 90.0
    pm = pin_model(GANTRY, pin.JointModelPrismaticUnaligned(axis))
    joints = {"root_joint": rail, **robot.joints}
    assert_close(dynamics_errors(model, pm, joints, rng), "gantry_arm on a rail")


def test_round_trip_through_to_pinocchio_matches_the_urdf_model(rng):
    builder, robot = load(GANTRY)
    model = builder.compile()
    pm_urdf, (pm_rt, order) = pin_model(GANTRY), to_pinocchio(model)
    idx = velocity_index(pm_urdf, robot.joints, model.n)
    data_urdf, data_rt = pm_urdf.createData(), pm_rt.createData()
    worst = {"M": 0.0, "nle": 0.0}
    for _ in range(N_STATES):
        q, qd = rng.normal(size=(2, model.n))
        M_ref, nle_ref = pin_dynamics(pm_urdf, data_urdf, robot.joints, q, qd, idx)
        M_rt, nle_rt = np.empty_like(M_ref), np.empty(model.n)
        M_rt[np.ix_(order, order)] = pin.crba(pm_rt, data_rt, q[order])
        nle_rt[order] = pin.nonLinearEffects(pm_rt, data_rt, q[order], qd[order])
        worst = {"M": max(worst["M"], rel(M_rt, M_ref)), "nle": max(worst["nle"], rel(nle_rt, nle_ref))}
    assert_close(worst, "to_pinocchio round trip")


# -- placements --------------------------------------------------------------------------------


def test_link_frames_tool_point_and_beam_tip_land_on_pinocchio_frames(rng):
    origin, tool_point, rod_length = np.array([0.4, -0.2, 0.1]), np.array([0.01, -0.02, 0.05]), 1.0
    builder, robot = load(GANTRY, origin=origin, prefix="g.")
    body, position = robot.point("tool0", tool_point)
    builder.add_frame("probe", body, position)
    rod = beam_from_physics(rod_length, 4, E=2.1e11, density=7850.0, diameter=0.02, inertia="solid")
    add_beam(
        builder,
        rod,
        parent=body,
        origin=position,
        axis=robot.direction("tool0", (0, 1, 0)),
        bending_axis=robot.direction("tool0", (1, 0, 0)),
        name="rod",
        tip_frame="rod.tip",
    )
    model = builder.compile()
    pm = pin_model(GANTRY)
    data = pm.createData()
    for _ in range(5):
        q = np.zeros(model.n)
        q[list(robot.joints.values())] = rng.normal(size=len(robot.joints))
        pin.framesForwardKinematics(pm, data, pin_configuration(pm, robot.joints, q))
        T, _ = orientations(model, q)
        for link, place in robot.links.items():
            oMf = data.oMf[pm.getFrameId(link, pin.FrameType.BODY)]
            moving = place.body >= 0
            got = frame_position(model, q, "g." + link) if moving else place.position
            rotation = T[place.body] @ place.rotation if moving else place.rotation
            np.testing.assert_allclose(got, oMf.translation + origin, rtol=0, atol=1e-14, err_msg=link)
            np.testing.assert_allclose(rotation, oMf.rotation, rtol=0, atol=1e-14, err_msg=link)
        tool = data.oMf[pm.getFrameId("tool0")]
        np.testing.assert_allclose(frame_position(model, q, "probe"), tool.act(tool_point) + origin, atol=1e-14)
        tip = tool.act(tool_point + np.array([0.0, rod_length, 0.0])) + origin
        np.testing.assert_allclose(frame_position(model, q, "rod.tip"), tip, atol=1e-14)


def test_body_attached_at_tool0_matches_pinocchio(rng):
    """A revolute clamp and a rod at robot.point('tool0', ...) about robot.direction(...),
    its inertia rotated with the link's rotation, against the same joint and body added to
    Pinocchio at the tool0 frame."""
    point, axis_local = np.array([0.0, 0.03, 0.02]), np.array([0.6, 0.0, 0.8])
    rod_mass, rod_com = 2.47, np.array([0.0, 0.5, 0.0])
    rod = rod_inertia(rod_mass, 1.0, "y", radius=0.01, thin=False)
    builder, robot = load(GANTRY)
    body, position = robot.point("tool0", point)
    R = robot.links["tool0"].rotation
    clamp = builder.revolute(
        "clamp", parent=body, axis=robot.direction("tool0", axis_local), origin=position, damping=0.7
    )
    builder.add_mass(clamp, mass=rod_mass, com=R @ rod_com, inertia=R @ rod @ R.T)
    model = builder.compile()

    pm = pin_model(GANTRY)
    tool = pm.frames[pm.getFrameId("tool0")]
    jid = pm.addJoint(
        tool.parentJoint,
        pin.JointModelRevoluteUnaligned(axis_local),
        tool.placement * pin.SE3(np.eye(3), point),
        "clamp",
    )
    pm.appendBodyToJoint(jid, pin.Inertia(rod_mass, rod_com, rod), pin.SE3.Identity())
    damping = pm.damping.copy()
    damping[pm.joints[jid].idx_v] = 0.7
    pm.damping = damping
    assert_close(dynamics_errors(model, pm, {**robot.joints, "clamp": clamp}, rng), "rod clamped at tool0")


def test_robot_description():
    """What the shipped file's comments say, and the UrdfRobot record."""
    builder, robot = load(GANTRY)
    assert robot.sha256 == hashlib.sha256(GANTRY.read_bytes()).hexdigest()
    assert robot.root == "base_link" and robot.links["base_link"].body == -1
    assert [
        robot.links[k].body for k in ("carriage", "riser", "turret", "upper_arm", "forearm", "flange", "tool0")
    ] == [0, 0, 1, 2, 3, 3, 3]
    body, position = robot.point("tool0")
    np.testing.assert_allclose(builder.joint_position(body) + position, [0.9, 0.0, 0.69], atol=1e-15)
    np.testing.assert_allclose(builder.joint_position("shoulder_pitch"), [0.3, 0.0, 1.23], atol=1e-15)
    np.testing.assert_allclose(robot.direction("tool0", (0, 0, 2)), [0, 0, -1], atol=1e-15)
    np.testing.assert_allclose(robot.direction("tool0", (1, 0, 0)), [0, 1, 0], atol=1e-15)
    frames = builder.compile().frames
    assert "tool0" in frames and "base_link" not in frames  # links on the base have no frame


def test_two_robots_in_one_builder_need_prefixes():
    builder, first = load(GANTRY)
    second = add_urdf(builder, GANTRY, parent="elbow", origin=(0.0, 0.0, -0.6), prefix="b.")
    model = builder.compile()
    assert model.n == 8 and second.joints["track_x"] == 4 and model.names[4] == "b.track_x"
    assert second.links["base_link"].body == first.joints["elbow"] and "b.tool0" in model.frames
    with pytest.raises(rfemb.ModelError, match=r"already has a joint named 'b.track_x'; pass another `prefix`"):
        add_urdf(builder, GANTRY, prefix="b.")


# -- errors ------------------------------------------------------------------------------------

VALID = """<?xml version="1.0"?>
<robot name="r">
  <link name="base"/>
  <link name="arm"><inertial><origin xyz="0.1 0 0" rpy="0 0 0"/><mass value="1.0"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial></link>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="arm"/>
    <origin xyz="0 0 0.5" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/><!--dynamics--></joint>
</robot>
"""
EXTRA_LINK = (
    '<link name="hand"><inertial><mass value="0.5"/><inertia ixx="1e-3" iyy="1e-3" izz="1e-3"/></inertial></link>'
)

# (replace this, by that, message fragments); the file name is checked for every case
BAD_URDFS = {
    "floating": (
        'type="revolute"',
        'type="floating"',
        ["joint 'shoulder'", "'floating' is not supported", "supported: revolute, continuous, prismatic, fixed"],
    ),
    "planar": ('type="revolute"', 'type="planar"', ["joint 'shoulder'", "'planar' is not supported"]),
    "no type": (' type="revolute"', "", ["joint 'shoulder'", "type None is not supported"]),
    "mimic": ("<!--dynamics-->", '<mimic joint="elbow" multiplier="2"/>', ["joint 'shoulder'", "<mimic>", "supported"]),
    "negative mass": ('value="1.0"', 'value="-1.0"', ["link 'arm' <inertial>", "≥ 0 kg, got -1.0"]),
    "nan mass": ('value="1.0"', 'value="nan"', ["link 'arm' <inertial>", "got nan"]),
    "not a number": ('value="1.0"', 'value="heavy"', ["invalid URDF", "could not convert string to float: 'heavy'"]),
    "not definite": ('ixx="0.01"', 'ixx="-0.01"', ["link 'arm' <inertial>", "positive semi-definite"]),
    "triangle": ('ixx="0.01"', 'ixx="0.05"', ["link 'arm' <inertial>", "triangle inequality I1 + I2 ≥ I3"]),
    "inertia near the float range": ('ixx="0.01"', 'ixx="1e308"', ["link 'arm' <inertial>", "triangle inequality"]),
    "inf inertia": ('iyy="0.02"', 'iyy="inf"', ["link 'arm' <inertial>", "<inertia> must be finite"]),
    "inertial origin": ('xyz="0.1 0 0"', 'xyz="0.1 nan 0"', ["link 'arm' <inertial>", "<origin> must be finite"]),
    "massless with inertia": (
        'value="1.0"',
        'value="0"',
        ["link 'arm' <inertial>", "on a body of mass 0; expected a zero tensor"],
    ),
    "no mass element": ('<mass value="1.0"/>', "", ["link 'arm' <inertial>", "needs both <mass> and <inertia>"]),
    "nan joint origin": ('xyz="0 0 0.5"', 'xyz="0 nan 0.5"', ["joint 'shoulder'", "<origin> must be finite"]),
    "inf rpy": ('rpy="0 0 0"/><axis', 'rpy="0 inf 0"/><axis', ["joint 'shoulder'", "<origin> must be finite"]),
    "zero axis": ('xyz="0 0 1"', 'xyz="0 0 0"', ["joint 'shoulder'", "<axis xyz> must be a finite non-zero"]),
    "nan axis": ('xyz="0 0 1"', 'xyz="0 nan 1"', ["joint 'shoulder'", "<axis xyz>"]),
    "negative damping": (
        "<!--dynamics-->",
        '<dynamics damping="-1"/>',
        ["joint 'shoulder' <dynamics>", "≥ 0, got -1.0"],
    ),
    "damping word": ("<!--dynamics-->", '<dynamics damping="lots"/>', ["joint 'shoulder' <dynamics>", "got 'lots'"]),
    "friction": (
        "<!--dynamics-->",
        '<dynamics damping="0.1" friction="0.5"/>',
        ["joint 'shoulder' <dynamics>", "`friction` 0.5 is not supported", "viscous `damping` only"],
    ),
    "unknown child": (
        '<child link="arm"/>',
        '<child link="armm"/>',
        ["joint 'shoulder'", "<child link='armm'> names no link (did you mean 'arm'?)"],
    ),
    "duplicate link": ('<link name="base"/>', '<link name="base"/><link name="base"/>', ["two links are named 'base'"]),
    "duplicate joint": (
        "</robot>",
        EXTRA_LINK + '<joint name="shoulder" type="fixed"><parent link="arm"/><child link="hand"/></joint></robot>',
        ["two joints are named 'shoulder'"],
    ),
    "two parents": (
        "</robot>",
        ('<joint name="again" type="fixed"><parent link="base"/><child link="arm"/></joint></robot>'),
        ["link 'arm' is the child of two joints, 'shoulder' and 'again'"],
    ),
    "two roots": ("</robot>", '<link name="loose"/></robot>', ["one root link; root links: 'base', 'loose'"]),
    "all in a loop": (
        "</robot>",
        ('<joint name="back" type="fixed"><parent link="arm"/><child link="base"/></joint></robot>'),
        ["root links: none (the joints form a loop)"],
    ),
    "detached loop": (
        "</robot>",
        (
            '<link name="a"/><link name="b"/><joint name="ab" type="fixed"><parent link="a"/>'
            '<child link="b"/></joint><joint name="ba" type="fixed"><parent link="b"/>'
            '<child link="a"/></joint></robot>'
        ),
        ["links 'a', 'b' are not connected to the root link 'base'"],
    ),
    "no parent element": ('<parent link="base"/>', "", ["invalid URDF: a required element", "is missing"]),
    "short xyz": ('xyz="0 0 0.5"', 'xyz="0 0.5"', ["invalid URDF: ValueError: could not broadcast"]),
    "no name": ('<link name="base"/>', "<link/>", ["invalid URDF: an element misses its 'name' attribute"]),
    "malformed": ("</robot>", "", ["not a well-formed XML file", "line"]),
    "not a robot": (VALID, '<model name="r"/>', ["the root element is <model>, expected <robot>"]),
    "no links": (VALID, '<robot name="r"/>', ["the robot has no links"]),
}


@pytest.mark.parametrize("case", sorted(BAD_URDFS))
def test_bad_urdf_is_a_one_line_model_error_naming_file_and_element(case, tmp_path):
    old, new, fragments = BAD_URDFS[case]
    assert old in VALID
    path = tmp_path / "robot.urdf"
    path.write_text(VALID.replace(old, new))
    with pytest.raises(rfemb.ModelError) as err:
        load(path)
    message = str(err.value)
    assert "\n" not in message and "robot.urdf" in message, message
    for fragment in fragments:
        assert fragment in message, message


def test_the_valid_template_loads(tmp_path):
    path = tmp_path / "robot.urdf"
    path.write_text(VALID)
    builder, robot = load(path)
    assert robot.joints == {"shoulder": 0} and builder.compile().mass.tolist() == [1.0]


def test_missing_file(tmp_path):
    with pytest.raises(rfemb.ModelError, match=r"cannot read URDF file '.*nothing\.urdf': No such file"):
        load(tmp_path / "nothing.urdf")


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"parent": "nowhere"}, "unknown body 'nowhere'"),
        ({"parent": 7}, "body index 7 out of range"),
        ({"origin": (0.0, 0.0)}, "add_urdf: `origin` must have shape (3,)"),
        ({"origin": (0.0, np.nan, 0.0)}, "add_urdf: `origin` must be finite"),
        ({"prefix": 3}, "add_urdf: `prefix` must be a string"),
    ],
)
def test_bad_arguments(kwargs, fragment):
    with pytest.raises(rfemb.ModelError) as err:
        load(GANTRY, **kwargs)
    assert fragment in str(err.value)


def test_unknown_link_and_bad_vectors():
    _, robot = load(GANTRY)
    with pytest.raises(
        rfemb.ModelError, match=r"gantry_arm\.urdf: no link 'tool' \(did you mean 'tool0'.*\?\); links: base_link"
    ):
        robot.point("tool", (0, 0, 0))
    with pytest.raises(rfemb.ModelError, match=r"no link 'forarm' \(did you mean 'forearm'"):
        robot.direction("forarm", (1, 0, 0))
    with pytest.raises(rfemb.ModelError, match=r"direction on link 'tool0' must be a non-zero vector"):
        robot.direction("tool0", (0, 0, 0))
    with pytest.raises(rfemb.ModelError, match=r"point on link 'tool0': `xyz` must have shape \(3,\)"):
        robot.point("tool0", (0, 0))
    with pytest.raises(rfemb.ModelError, match=r"no shipped robot 'gantry' \(did you mean 'gantry_arm'\?\)"):
        shipped_robot("gantry")
