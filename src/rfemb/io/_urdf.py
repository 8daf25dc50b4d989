"""Robots from URDF files, added to a :class:`~rfemb.model.TreeBuilder`.

The file is read with the PyPI parser ``yourdfpy`` (the ``urdf`` extra; meshes and scene
graphs are not loaded). What is used of it:

* links: ``<inertial>`` (origin with rpy, mass, inertia tensor about the centre of mass,
  written in the inertial frame);
* joints of type ``revolute``, ``continuous`` (the same as revolute), ``prismatic`` and
  ``fixed``: parent, child, ``<origin xyz rpy>``, ``<axis>`` and ``<dynamics damping>``,
  which becomes the rfemb joint damping (Q = -c q', N·m·s/rad or N·s/m).

Ignored: ``<limit>`` (rfemb joints have no limits), ``<safety_controller>``,
``<calibration>``, visual and collision geometry, transmissions and ``<gazebo>`` tags.
Rejected with a :class:`~rfemb._errors.ModelError`: ``floating`` and ``planar`` joints,
``<mimic>`` joints, a non-zero ``<dynamics friction>`` (rfemb has no Coulomb friction),
and any topology other than one tree of uniquely named links.

rfemb needs every body frame parallel to the base frame at q = 0 (DESIGN §1), URDF frames
carry rpy rotations. So every link's pose at q = 0 is computed first, and joint locations,
axes, centres of mass and inertia tensors (R I Rᵀ) are written in base-frame directions.
Each movable joint creates one rfemb body; a link hanging on a fixed joint is merged into
its moving predecessor's body (:meth:`TreeBuilder.add_mass`, parallel-axis theorem), or,
when it is fixed to a robot mounted on the base, is not part of the moving tree at all.
"""

from __future__ import annotations

import hashlib
import io
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rfemb._errors import ModelError
from rfemb._validate import inertia_problem, vector3
from rfemb.io._schema import did_you_mean, read_limited
from rfemb.model import TreeBuilder

__all__ = ["SUPPORTED_JOINTS", "LinkPlacement", "UrdfRobot", "add_urdf", "shipped_robot"]

MAX_URDF_BYTES = 2**24
"""Largest URDF file read (16 MiB; meshes are separate files and are not read)."""

SUPPORTED_JOINTS = ("revolute", "continuous", "prismatic", "fixed")
"""URDF joint types :func:`add_urdf` accepts."""

_ROBOTS_DIR = Path(__file__).parent / "models" / "robots"


def shipped_robot(name: str) -> Path:
    """Path of a URDF robot shipped with rfemb (``models/robots/{name}.urdf``), e.g.
    ``"gantry_arm"``."""
    available = sorted(p.stem for p in _ROBOTS_DIR.glob("*.urdf"))
    if name not in available:
        raise ModelError(f"no shipped robot {name!r}{did_you_mean(name, available)}; shipped: {', '.join(available)}")
    return _ROBOTS_DIR / f"{name}.urdf"


@dataclass(frozen=True, eq=False)
class LinkPlacement:
    """Where a URDF link sits in the rfemb tree.

    Attributes:
      body: rfemb body index that carries the link, -1 for a link fixed to the base.
      position: (3,) m, the link frame's origin in that body's frame (the base frame for -1).
      rotation: (3, 3) link frame -> base frame at q = 0 (= link -> body frame at any q).
    """

    body: int
    position: np.ndarray
    rotation: np.ndarray


@dataclass(frozen=True, eq=False)
class UrdfRobot:
    """A URDF robot added to a builder by :func:`add_urdf`.

    Attributes:
      path: the URDF file.  sha256: hex SHA-256 of its bytes.  root: name of its root link.
      joints: URDF name of every movable joint -> rfemb joint (= body) index.
      links: URDF link name -> :class:`LinkPlacement`.
    """

    path: Path
    sha256: str
    root: str
    joints: dict[str, int]
    links: dict[str, LinkPlacement]

    def placement(self, link: str) -> LinkPlacement:
        """The :class:`LinkPlacement` of `link`; an unknown name is a ModelError."""
        try:
            return self.links[link]
        except (KeyError, TypeError):
            raise ModelError(
                f"{self.path}: no link {link!r}{did_you_mean(link, self.links)}; links: {', '.join(self.links)}"
            ) from None

    def point(self, link: str, xyz=(0.0, 0.0, 0.0)) -> tuple[int, np.ndarray]:
        """A point given in `link`'s frame (xyz (3,), m) as (rfemb body index, position (3,)
        m in that body's frame), ready for ``TreeBuilder.revolute(parent=body, origin=...)``
        or ``add_frame``. The body is -1 (the base) for a link fixed to the base."""
        place = self.placement(link)
        local = vector3("xyz", xyz, where=f"{self.path}: point on link {link!r}")
        return place.body, place.position + place.rotation @ local

    def direction(self, link: str, vector) -> np.ndarray:
        """A direction given in `link`'s frame (vector (3,), non-zero) as a base-frame unit
        vector (3,) at q = 0, e.g. a joint or beam axis."""
        place = self.placement(link)
        v = place.rotation @ vector3("vector", vector, where=f"{self.path}: direction on link {link!r}")
        norm = np.linalg.norm(v)
        if norm < 1e-12:
            raise ModelError(f"{self.path}: direction on link {link!r} must be a non-zero vector, got {list(vector)}")
        return v / norm


def add_urdf(builder: TreeBuilder, path, *, parent=None, origin=(0.0, 0.0, 0.0), prefix: str = "") -> UrdfRobot:
    """Add the robot of URDF file `path` to `builder`.

    Args:
      builder: the tree to extend (its gravity applies; URDF has none).
      path: URDF file (str or path-like).
      parent: None mounts the root link on the fixed base (the root link and every link
        fixed to it do not move: their inertia is dropped); otherwise the existing body
        (index or name) that carries the robot, into which the root link's mass is merged.
      origin: (3,) m, the root link frame's position in the parent's frame; the root link
        frame is parallel to the parent's.
      prefix: prepended to every rfemb joint name (the URDF movable joint's name) and to
        every frame name (one frame per link on a moving body, at the link's origin).

    Every movable joint becomes an rfemb joint with the URDF damping and no stiffness;
    joint limits are ignored. Bodies are numbered depth-first in document order.

    Returns:
      :class:`UrdfRobot` mapping URDF joint and link names to the rfemb tree.

    Raises:
      ModelError: the file cannot be read or parsed (the parser's reason), uses an
        unsupported feature (see the module docstring), or has invalid data (negative
        mass, non-finite numbers, an inertia that is not positive definite, a zero axis),
        named by file and URDF element; also for a bad `parent`, `origin` or `prefix`, or a
        prefixed joint name the builder already has. Everything is checked before the
        builder is changed, except a prefixed frame name the builder already has (the
        builder offers no look-up of frames): that error leaves part of the robot added.
    """
    if not isinstance(prefix, str):
        raise ModelError(f"add_urdf: `prefix` must be a string, got {prefix!r}")
    mount = builder.body_index(parent)
    root_position = vector3("origin", origin, where="add_urdf")
    path = Path(os.fspath(path))
    data, robot = _read(path)
    links = _checked_links(path, robot)
    joints = _checked_joints(path, robot, links)
    root, children = _tree(path, links, joints)
    for joint in joints.values():
        if joint.type != "fixed":
            _ensure_new_joint_name(builder, path, prefix + joint.name)
    placements, joint_index = _build(builder, path, root, children, links, mount, root_position, prefix)
    return UrdfRobot(
        path=path, sha256=hashlib.sha256(data).hexdigest(), root=root, joints=joint_index, links=placements
    )


# -- reading and checking --------------------------------------------------------------------


def _read(path: Path):
    """(bytes of the file, yourdfpy Robot); every failure is a one-line ModelError."""
    try:
        import yourdfpy
        from lxml import etree  # yourdfpy's own XML library
    except ImportError as exc:
        raise ModelError(f"reading URDF files needs yourdfpy (pip install 'rfemb[urdf]'): {exc}") from None
    try:
        data = read_limited(path, MAX_URDF_BYTES)
    except OSError as exc:
        raise ModelError(f"cannot read URDF file {str(path)!r}: {exc.strerror or exc}") from None
    if data is None:
        raise ModelError(f"{path}: larger than {MAX_URDF_BYTES} bytes; expected a URDF file of at most 16 MiB")
    try:
        # yourdfpy silently recovers from malformed XML: check well-formedness first
        xml_root = etree.fromstring(data)
    except etree.XMLSyntaxError as exc:
        raise ModelError(f"{path}: not a well-formed XML file: {_one_line(exc)}") from None
    if xml_root.tag != "robot":
        raise ModelError(f"{path}: the root element is <{xml_root.tag}>, expected <robot>")
    try:
        with np.errstate(invalid="ignore"):  # non-finite rpy: reported by the checks that follow
            urdf = yourdfpy.URDF.load(
                io.BytesIO(data),
                build_scene_graph=False,
                build_collision_scene_graph=False,
                load_meshes=False,
                load_collision_meshes=False,
            )
    except KeyError as exc:
        raise ModelError(f"{path}: invalid URDF: an element misses its {exc} attribute") from None
    except AttributeError as exc:  # yourdfpy reads <joint>'s <parent> and <child> unchecked
        raise ModelError(
            f"{path}: invalid URDF: a required element (a joint's <parent> or <child>?) is missing: {_one_line(exc)}"
        ) from None
    except (ValueError, TypeError, IndexError) as exc:  # what yourdfpy's parsing raises
        raise ModelError(f"{path}: invalid URDF: {type(exc).__name__}: {_one_line(exc)}") from None
    return data, urdf.robot


def _checked_links(path: Path, robot) -> dict:
    """Links by name, each with valid inertial data."""
    links = {}
    for link in robot.links:
        if link.name in links:
            raise ModelError(f"{path}: two links are named {link.name!r}; link names must be unique")
        links[link.name] = link
        _link_inertia(path, link)
    if not links:
        raise ModelError(f"{path}: the robot has no links")
    return links


def _link_inertia(path: Path, link) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """(mass kg, COM (3,) m in the link frame, rotation (3, 3) inertial -> link frame,
    inertia (3, 3) kg·m² about the COM in the inertial frame) of a link, checked."""
    where = f"{path}: link {link.name!r} <inertial>"
    inertial = link.inertial
    if inertial is None:
        return 0.0, np.zeros(3), np.eye(3), np.zeros((3, 3))
    if inertial.mass is None or inertial.inertia is None:
        raise ModelError(f"{where}: needs both <mass> and <inertia>")
    pose = np.eye(4) if inertial.origin is None else np.asarray(inertial.origin, dtype=float)
    mass, tensor = float(inertial.mass), np.asarray(inertial.inertia, dtype=float)
    if not np.isfinite(mass) or mass < 0.0:
        raise ModelError(f"{where}: <mass value> must be a finite number ≥ 0 kg, got {mass}")
    if not np.isfinite(pose).all():
        raise ModelError(f"{where}: <origin> must be finite, got xyz {pose[:3, 3].tolist()}")
    if not np.isfinite(tensor).all():
        raise ModelError(f"{where}: <inertia> must be finite, got {tensor.tolist()}")
    problem = inertia_problem(mass, tensor)
    if problem:
        raise ModelError(f"{where}: <inertia>: {problem}")
    return mass, pose[:3, 3], pose[:3, :3], tensor


def _checked_joints(path: Path, robot, links: dict) -> dict:
    """Joints by name, each of a supported type with valid data."""
    joints = {}
    for joint in robot.joints:
        if joint.name in joints:
            raise ModelError(f"{path}: two joints are named {joint.name!r}; joint names must be unique")
        joints[joint.name] = joint
        _check_joint(path, joint, links)
    return joints


def _check_joint(path: Path, joint, links: dict) -> None:
    where = f"{path}: joint {joint.name!r}"
    if joint.type not in SUPPORTED_JOINTS:
        raise ModelError(f"{where}: type {joint.type!r} is not supported; supported: {', '.join(SUPPORTED_JOINTS)}")
    if joint.mimic is not None:
        raise ModelError(
            f"{where}: <mimic> joints are not supported (every rfemb joint is an independent "
            f"coordinate); supported: {', '.join(SUPPORTED_JOINTS)} without <mimic>"
        )
    for role in ("parent", "child"):
        name = getattr(joint, role)
        if name not in links:
            raise ModelError(f"{where}: <{role} link={name!r}> names no link{did_you_mean(name, links)}")
    if joint.origin is not None and not np.isfinite(joint.origin).all():
        raise ModelError(f"{where}: <origin> must be finite, got xyz {np.asarray(joint.origin)[:3, 3].tolist()}")
    if joint.type != "fixed":
        axis = np.asarray(joint.axis, dtype=float)
        if axis.shape != (3,) or not np.isfinite(axis).all() or np.linalg.norm(axis) < 1e-12:
            raise ModelError(f"{where}: <axis xyz> must be a finite non-zero 3-vector, got {axis.tolist()}")
    _joint_damping(path, joint)


def _joint_damping(path: Path, joint) -> float:
    """URDF <dynamics damping> (0 if absent), checked; a non-zero friction is rejected."""
    where = f"{path}: joint {joint.name!r} <dynamics>"
    dynamics = joint.dynamics
    if dynamics is None:
        return 0.0
    values = {}
    for key in ("damping", "friction"):
        raw = getattr(dynamics, key)
        try:
            values[key] = 0.0 if raw is None else float(raw)
        except ValueError:
            raise ModelError(f"{where}: `{key}` must be a number, got {raw!r}") from None
    if not np.isfinite(values["damping"]) or values["damping"] < 0.0:
        raise ModelError(f"{where}: `damping` must be a finite number ≥ 0, got {values['damping']}")
    if values["friction"] != 0.0:
        raise ModelError(
            f"{where}: `friction` {values['friction']} is not supported (rfemb has no Coulomb "
            "friction); supported: viscous `damping` only"
        )
    return values["damping"]


def _tree(path: Path, links: dict, joints: dict) -> tuple[str, dict]:
    """(root link name, link name -> its child joints in document order); one tree."""
    children = {name: [] for name in links}
    parent_joint = {}
    for joint in joints.values():
        if joint.child in parent_joint:
            raise ModelError(
                f"{path}: link {joint.child!r} is the child of two joints, "
                f"{parent_joint[joint.child]!r} and {joint.name!r} (closed chains are not supported)"
            )
        parent_joint[joint.child] = joint.name
        children[joint.parent].append(joint)
    roots = [name for name in links if name not in parent_joint]
    if len(roots) != 1:
        found = ", ".join(map(repr, roots)) or "none (the joints form a loop)"
        raise ModelError(f"{path}: the links must form one tree with one root link; root links: {found}")
    reached, stack = set(), [roots[0]]
    while stack:
        name = stack.pop()
        reached.add(name)
        stack.extend(j.child for j in children[name])
    if len(reached) != len(links):
        loose = sorted(set(links) - reached)
        raise ModelError(
            f"{path}: links {', '.join(map(repr, loose))} are not connected to the root "
            f"link {roots[0]!r} (the joints form a loop)"
        )
    return roots[0], children


def _ensure_new_joint_name(builder: TreeBuilder, path: Path, name: str) -> None:
    try:
        builder.body_index(name)
    except ModelError:
        return
    raise ModelError(f"{path}: the builder already has a joint named {name!r}; pass another `prefix`")


# -- building ----------------------------------------------------------------------------------


def _build(builder, path, root, children, links, mount, root_position, prefix):
    """Walk the tree depth-first in document order, adding joints, masses and frames.

    Poses are (position (3,), rotation (3, 3)) of link frames at q = 0 in the mount frame
    (the parent body's frame, or the base frame), which is parallel to the base frame.
    Returns (link placements, URDF joint name -> rfemb index)."""
    body_origin = {mount: np.zeros(3)}
    placements, joint_index = {}, {}
    stack = [(None, root, mount, root_position, np.eye(3))]
    while stack:
        joint, name, body, position, rotation = stack.pop()
        if joint is not None and joint.type != "fixed":
            body = _add_joint(builder, path, joint, prefix, body, position - body_origin[body], rotation)
            body_origin[body] = position
            joint_index[joint.name] = body
        local = position - body_origin[body]
        placements[name] = LinkPlacement(body=body, position=_frozen(local), rotation=_frozen(rotation))
        if body >= 0:
            _add_link_mass(builder, path, links[name], body, local, rotation)
            builder.add_frame(prefix + name, body, local)
        for child in reversed(children[name]):
            stack.append((child, child.child, body, *_child_pose(child, position, rotation)))
    return {name: placements[name] for name in links}, joint_index  # links in document order


def _child_pose(joint, position: np.ndarray, rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pose of the joint's child link frame at q = 0 from its parent link's pose."""
    offset = np.eye(4) if joint.origin is None else np.asarray(joint.origin, dtype=float)
    return position + rotation @ offset[:3, 3], rotation @ offset[:3, :3]


def _add_joint(builder, path, joint, prefix, parent_body, origin, rotation) -> int:
    """Add the rfemb joint of a movable URDF joint (axis in the child frame) and its body."""
    add = builder.prismatic if joint.type == "prismatic" else builder.revolute
    return add(
        prefix + joint.name,
        parent=parent_body,
        axis=rotation @ np.asarray(joint.axis, dtype=float),
        origin=origin,
        damping=_joint_damping(path, joint),
    )


def _add_link_mass(builder, path, link, body, position, rotation) -> None:
    """Merge a link's inertial data into `body` (link frame at `position` in the body frame,
    `rotation` link -> base frame)."""
    mass, com, inertial_rotation, tensor = _link_inertia(path, link)
    if mass == 0.0:
        return
    to_base = rotation @ inertial_rotation
    builder.add_mass(body, mass=mass, com=position + rotation @ com, inertia=to_base @ tensor @ to_base.T)


# -- helpers -----------------------------------------------------------------------------------


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())
