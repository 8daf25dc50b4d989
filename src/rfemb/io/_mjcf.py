"""MJCF (MuJoCo XML) export of any rfemb :class:`~rfemb.model.Model`.

The tree is mapped one to one, with no scenario-specific code:

* nested ``<body>`` elements following ``model.parent``; one ``hinge`` (revolute) or
  ``slide`` (prismatic) joint per rfemb joint, with rfemb's axis, its location as ``pos``
  and its spring-damper as ``stiffness``, ``damping`` and ``springref`` (= rest), so that
  MuJoCo's ``qfrc_passive`` is rfemb's ``Q = -k (q - rest) - c q'``;
* ``<inertial>`` with mass, COM and ``fullinertia``: rfemb inertias are about the COM in
  base-frame directions, which are the body-frame directions at q = 0, so every body quat
  is the identity and ``qpos = 0`` is rfemb's q = 0 (``ref = 0``);
* one ``<site>`` per rfemb frame (the beam tip among them), gravity from the model,
  ``<compiler angle="radian" inertiafromgeom="false">`` (SI units; the drawn geoms carry
  no mass), contacts off, and a comment header saying what the file holds.

MuJoCo's dof k is rfemb joint ``depth_first_order(model)[k]``
(:func:`rfemb.io._pinocchio.depth_first_order`): MuJoCo numbers joints in document order.

**Massless bodies.** MuJoCo refuses a moving body whose mass or a principal moment of
inertia is below mjMINVAL = 1e-15 (unless it has a joint-less child with mass, which an
rfemb body never has: every rfemb body has its own joint). A massless rfemb connector
with exactly one child and no exported frame is therefore *merged* into that child: the
MuJoCo body carries both joints, which MuJoCo applies in sequence, each about an axis
turned by the previous ones -- exactly a chain through a massless connector, no
approximation. Any other body whose mass is below :data:`TINY_MASS` gets that mass, and
a body whose inertia is singular or on the edge of the triangle inequality (a point mass,
a thin rod, a flat plate) gets :data:`TINY_INERTIA` (or 1e-14 of its largest principal
moment, whichever is larger) added to every principal moment; these *stand-ins* are
listed in the header. :func:`exported_model` returns the rfemb model the file represents
exactly (stand-ins included), e.g. to compare MuJoCo with rfemb.

**Drives.** The file describes the tree, not a motion: rfemb's prescribed drives (exact
q_d(t)) have no MuJoCo equivalent. Joints listed in ``driven`` get one ``general``
actuator each, named after the joint, with force ``kp (q_ref - q) + kv (q'_ref - q')``
(gain 1 on ``ctrl``, affine bias ``-kp q - kv q'``): a MuJoCo user drives joint j along
q_ref(t) by setting ``ctrl = kp q_ref + kv q'_ref`` each step. With the default
``implicitfast`` integrator the kv term is treated implicitly, so high gains track closely
(kp = 1e9, kv = 1e6 follow rfemb's planar drives to 3e-7 rad at a 1.8e-4 s step); the explicit integrators
(``Euler``, ``RK4``) need far lower gains. ``initial`` adds a keyframe "initial" (state and
the matching ``ctrl``) to start from, e.g. rfemb's initial equilibrium.
"""

from __future__ import annotations

import dataclasses
import math
import textwrap
from collections.abc import Iterable
from dataclasses import dataclass, field
from xml.sax.saxutils import quoteattr

import numpy as np
from scipy.linalg import eigh

from rfemb._errors import ModelError
from rfemb._validate import number
from rfemb._version import __version__
from rfemb.dynamics import mass_matrix_and_bias
from rfemb.io._files import atomic_path
from rfemb.io._pinocchio import depth_first_order
from rfemb.model import JointKind, Model

__all__ = [
    "INTEGRATORS",
    "MAX_NESTING",
    "TINY_INERTIA",
    "TINY_MASS",
    "default_timestep",
    "exported_model",
    "to_mjcf",
    "write_mjcf",
]

TINY_MASS = 1e-9
"""kg, the least mass of an exported body (stand-in for massless bodies MuJoCo cannot merge)."""

TINY_INERTIA = 1e-14
"""kg·m², the least inertia added to a singular or edge-case inertia tensor."""

RELATIVE_INERTIA = 1e-14
"""The added inertia is at least this fraction of the body's largest principal moment, so
that it stays above the round-off of MuJoCo's eigen-decomposition."""

INTEGRATORS = ("implicitfast", "implicit", "Euler", "RK4")
"""MuJoCo integrators accepted by :func:`to_mjcf`."""

MAX_NESTING = 496
"""Deepest nesting of MuJoCo bodies in a loadable file: MuJoCo's XML parser (tinyxml2)
refuses elements nested more than 500 deep (measured: 496 bodies load, 497 do not)."""

MAX_TIMESTEP = 1e-3
"""s, the automatic timestep's upper bound (a model without stiff springs)."""


@dataclass
class _MjBody:
    """One MuJoCo body: the rfemb joints it carries (in order) and its placement."""

    joints: list  # rfemb joint indices, applied in this order
    joint_pos: list  # (3,) position of each joint in this body's frame, m
    pos: np.ndarray  # body position in the parent MuJoCo body's frame, m
    parent: int  # index of the parent MuJoCo body in document order, -1 for the world
    depth: int  # nesting level, 1 for a child of the world
    children: list = field(default_factory=list)  # indices of the child MuJoCo bodies

    @property
    def last(self) -> int:
        """The rfemb body whose inertia, frames and children live here."""
        return self.joints[-1]

    @property
    def offset(self) -> np.ndarray:
        """Position (3,) of `last`'s origin in this body's frame, m."""
        return self.joint_pos[-1]


@dataclass(frozen=True)
class _Options:
    """Validated arguments of :func:`to_mjcf`."""

    name: str
    timestep: float
    integrator: str
    sites: tuple
    driven: tuple
    kp: float
    kv: float
    initial: tuple | None
    massless: str


# --------------------------------------------------------------------------------------
# the tree MuJoCo sees
# --------------------------------------------------------------------------------------
def _mujoco_tree(model: Model, sites: tuple, massless: str) -> list[_MjBody]:
    """Group rfemb bodies into MuJoCo bodies, merging massless connectors; the bodies in
    document (depth-first) order."""
    n_children = np.bincount(np.asarray(model.parent) + 1, minlength=model.n + 1)[1:]
    framed = {model.frames[name][0] for name in sites}
    bodies, owner = [], {}  # owner[i]: index of the MuJoCo body holding rfemb body i

    def mergeable(p):
        return p >= 0 and massless == "merge" and model.mass[p] == 0.0 and n_children[p] == 1 and p not in framed

    for i in map(int, depth_first_order(model)):
        p = int(model.parent[i])
        if mergeable(p):  # the connector p's only child joins p's MuJoCo body
            owner[i] = owner[p]
            body = bodies[owner[i]]
            body.joints.append(i)
            body.joint_pos.append(body.offset + model.origin[i])
            continue
        up = owner.get(p, -1)
        owner[i] = len(bodies)
        if up < 0:
            bodies.append(_MjBody([i], [np.zeros(3)], np.array(model.origin[i], float), -1, 1))
        else:
            bodies[up].children.append(owner[i])
            bodies.append(_MjBody([i], [np.zeros(3)], bodies[up].offset + model.origin[i], up, bodies[up].depth + 1))
    deepest = max(bodies, key=lambda b: b.depth)
    if deepest.depth > MAX_NESTING:
        raise ModelError(
            f"to_mjcf: the tree nests {deepest.depth} MuJoCo bodies (down to body "
            f"{model.names[deepest.last]!r}); MuJoCo's XML parser accepts at most {MAX_NESTING}"
        )
    return bodies


def _inertial(model: Model, i: int) -> tuple[float, np.ndarray, bool]:
    """(mass kg, inertia (3, 3) kg·m² about the COM, stand-in?) that body i is exported with."""
    mass = float(model.mass[i])
    inertia = np.asarray(model.inertia[i], float)
    principal = np.linalg.eigvalsh(inertia)  # ascending
    added = max(TINY_INERTIA, RELATIVE_INERTIA * principal[-1])
    singular = principal[0] < added or principal[0] + principal[1] - principal[2] < added
    if singular:
        inertia = inertia + added * np.eye(3)
    return max(mass, TINY_MASS), inertia, bool(singular or mass < TINY_MASS)


# --------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------
def _names(kind: str, values, known) -> tuple:
    """`values` as a tuple without repeats, each checked by `known`."""
    if isinstance(values, (str, bytes)) or not isinstance(values, Iterable):
        raise ModelError(f"to_mjcf: `{kind}` must be a collection of names, got {values!r}")
    out = tuple(known(v) for v in values)
    if len(set(out)) != len(out):
        raise ModelError(f"to_mjcf: `{kind}` lists an entry twice: {list(values)!r}")
    return out


def _frame_name(model: Model):
    def known(name):
        if name not in model.frames:
            raise ModelError(
                f"to_mjcf: unknown frame {name!r} in `sites`; the model's frames: {', '.join(model.frames) or 'none'}"
            )
        return name

    return known


def _check_model(model) -> Model:
    if not isinstance(model, Model):
        raise ModelError(f"`model` must be an rfemb Model (TreeBuilder.compile()), got {type(model).__name__}")
    return model


def _options(model: Model, name, timestep, integrator, sites, driven, kp, kv, initial, massless) -> _Options:
    """Check every argument of :func:`to_mjcf`; ModelError names the bad one."""
    if not isinstance(name, str) or not name.strip():
        raise ModelError(f"to_mjcf: `name` must be a non-empty string, got {name!r}")
    if integrator not in INTEGRATORS:
        raise ModelError(f"to_mjcf: `integrator` must be one of {', '.join(INTEGRATORS)}, got {integrator!r}")
    if massless not in ("merge", "tiny"):
        raise ModelError(f"to_mjcf: `massless` must be 'merge' or 'tiny', got {massless!r}")
    sites = tuple(model.frames) if sites is None else _names("sites", sites, _frame_name(model))
    driven = tuple(sorted(_names("driven", driven, model.joint_index)))
    if initial is not None:
        if not isinstance(initial, (tuple, list)) or len(initial) != 2:
            raise ModelError(f"to_mjcf: `initial` must be a pair (q, q') of ({model.n},) vectors, got {initial!r}")
        initial = (model.state_vector("q", initial[0]), model.state_vector("qd", initial[1]))
    return _Options(
        name=name,
        timestep=None if timestep is None else number("timestep", timestep, where="to_mjcf", low=0.0, strict=True),
        integrator=integrator,
        sites=sites,
        driven=driven,
        kp=number("kp", kp, where="to_mjcf", low=0.0, strict=True),
        kv=number("kv", kv, where="to_mjcf", low=0.0),
        initial=initial,
        massless=massless,
    )


# --------------------------------------------------------------------------------------
# public functions
# --------------------------------------------------------------------------------------
def exported_model(model: Model, *, sites=None, massless: str = "merge") -> Model:
    """The rfemb model that :func:`to_mjcf` with the same `sites` and `massless` represents
    exactly: `model` with the stand-in masses and inertias of the module docstring (merged
    connectors stay massless: merging is exact). Equal to `model` when no stand-in is needed."""
    opts = _options(_check_model(model), "rfemb", None, "implicitfast", sites, (), 1.0, 0.0, None, massless)
    mass, inertia = np.array(model.mass, float), np.array(model.inertia, float)
    for body in _mujoco_tree(model, opts.sites, opts.massless):
        mass[body.last], inertia[body.last], _ = _inertial(model, body.last)
    for arr in (mass, inertia):
        arr.setflags(write=False)
    return dataclasses.replace(model, mass=mass, inertia=inertia)


def default_timestep(model: Model) -> float:
    """s, the automatic MuJoCo timestep: 1/ω_max, half the stability limit 2/ω_max of
    MuJoCo's explicit joint springs, ω_max (rad/s) the stiffest mode of the joint springs
    on the mass matrix at the rest pose (q = rest); at most 1e-3 s.

    Damping is implicit in ``implicitfast`` and only widens the limit; actuator gains are
    not counted (their kv term is implicit too)."""
    model = _check_model(model)
    if not (model.stiffness > 0.0).any():
        return MAX_TIMESTEP
    M, _ = mass_matrix_and_bias(model, model.rest, np.zeros(model.n))
    omega_max = math.sqrt(eigh(np.diag(model.stiffness), M, eigvals_only=True)[-1])
    return min(MAX_TIMESTEP, 1.0 / omega_max)


def to_mjcf(
    model: Model,
    *,
    name: str = "rfemb",
    timestep: float | None = None,
    integrator: str = "implicitfast",
    sites=None,
    driven=(),
    kp: float = 1e9,
    kv: float = 1e6,
    initial=None,
    massless: str = "merge",
) -> str:
    """MJCF document (str) of `model`; see the module docstring for the mapping.

    Args:
      name: the ``<mujoco model=...>`` name.
      timestep: s; None: :func:`default_timestep`.
      integrator: one of :data:`INTEGRATORS`.
      sites: frame names to export as sites; None: every frame of the model.
      driven: joints (names or indices) that get a PD actuator named after the joint,
        force = kp (q_ref - q) + kv (q'_ref - q') with ctrl = kp q_ref + kv q'_ref.
      kp: N·m/rad (N/m), > 0.  kv: N·m·s/rad (N·s/m), ≥ 0.
      initial: optional (q (n,), q' (n,)), rfemb order, rad/m and rad/s, m/s: keyframe
        "initial" with that state and the actuators' matching ctrl.
      massless: "merge" (massless connectors merged into their only child: exact) or
        "tiny" (every rfemb body is its own MuJoCo body, massless ones with stand-ins).

    Raises:
      ModelError: `model` is not a Model, an option is invalid, or the MuJoCo bodies would
        nest deeper than :data:`MAX_NESTING`.
    """
    model = _check_model(model)
    opts = _options(model, name, timestep, integrator, sites, driven, kp, kv, initial, massless)
    if opts.timestep is None:
        opts = dataclasses.replace(opts, timestep=default_timestep(model))
    bodies = _mujoco_tree(model, opts.sites, opts.massless)
    lines = [
        f"<mujoco model={quoteattr(opts.name)}>",
        *_header(model, bodies, opts),
        '  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>',
        f'  <option timestep="{opts.timestep!r}" integrator="{opts.integrator}" gravity="{_fmt(model.gravity)}">',
        '    <flag contact="disable"/>',
        "  </option>",
        "  <worldbody>",
    ]
    lines += _bodies_xml(model, bodies, opts.sites)
    lines.append("  </worldbody>")
    lines += _actuators_xml(model, opts)
    lines += _keyframe_xml(model, opts)
    lines.append("</mujoco>")
    return "\n".join(lines) + "\n"


def write_mjcf(model: Model, path, **options) -> str:
    """Write :func:`to_mjcf` (`options` passed on) to `path` atomically
    (:func:`rfemb.io._files.atomic_path`: a temporary file next to `path` replaces it only
    when complete); returns the text written.

    Raises:
      ModelError: as :func:`to_mjcf`.  OSError: `path` cannot be written.
    """
    text = to_mjcf(model, **options)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return text


# --------------------------------------------------------------------------------------
# XML pieces
# --------------------------------------------------------------------------------------
def _fmt(v) -> str:
    """Numbers as an MJCF attribute value (full precision)."""
    return " ".join(repr(float(x)) for x in np.ravel(v))


def _draw_radius(model: Model) -> float:
    """m, radius of the drawn links: 1 % of the largest joint or frame distance from the base at q = 0."""
    joints = model.chain @ np.asarray(model.origin, float)
    frames = [joints[b] + p for b, p in model.frames.values()]
    extent = max(np.linalg.norm(np.vstack([joints, *frames]), axis=1).max(), 1e-3)
    return float(0.01 * extent)


_DRAWN = 'contype="0" conaffinity="0" group="1"'
_LINK, _MASS = "0.6 0.6 0.7 1", "0.8 0.3 0.2 1"


def _geoms_xml(model: Model, bodies: list[_MjBody], body: _MjBody, sites: tuple, radius: float, pad: str) -> list[str]:
    """Massless, contact-free drawing aids: capsules from the body's origin to its joints,
    children and sites, a sphere at the COM."""
    ends = [
        *body.joint_pos[:-1],
        *(bodies[c].pos for c in body.children),
        *(body.offset + model.frames[s][1] for s in sites if model.frames[s][0] == body.last),
    ]
    start = _fmt(body.offset)
    lines = [
        f'{pad}<geom type="capsule" size="{radius!r}" fromto="{start} {_fmt(end)}" {_DRAWN} rgba="{_LINK}"/>'
        for end in ends
        if np.linalg.norm(end - body.offset) > radius
    ]
    if model.mass[body.last] > 0.0:
        com = _fmt(body.offset + model.com[body.last])
        lines.append(f'{pad}<geom type="sphere" size="{2.0 * radius!r}" pos="{com}" {_DRAWN} rgba="{_MASS}"/>')
    return lines


def _bodies_xml(model: Model, bodies: list[_MjBody], sites: tuple) -> list[str]:
    """The nested ``<body>`` elements of the worldbody (built without recursion)."""
    radius = _draw_radius(model)
    lines, open_bodies = [], []  # indices of the bodies still open, outermost first
    for k, body in enumerate(bodies):
        while open_bodies and open_bodies[-1] != body.parent:
            open_bodies.pop()
            lines.append("  " * (len(open_bodies) + 2) + "</body>")
        lines += _body_xml(model, bodies, body, sites, radius, "  " * (len(open_bodies) + 2))
        open_bodies.append(k)
    while open_bodies:
        open_bodies.pop()
        lines.append("  " * (len(open_bodies) + 2) + "</body>")
    return lines


def _body_xml(model: Model, bodies: list[_MjBody], body: _MjBody, sites: tuple, radius: float, pad: str) -> list[str]:
    """The opening tag of `body` and its joints, inertial, geoms and sites."""
    i = body.last
    lines = [f'{pad}<body name={quoteattr("b_" + model.names[i])} pos="{_fmt(body.pos)}">']
    for j, jpos in zip(body.joints, body.joint_pos):
        kind = "hinge" if model.kind[j] == JointKind.REVOLUTE else "slide"
        lines.append(
            f'{pad}  <joint name={quoteattr(model.names[j])} type="{kind}" pos="{_fmt(jpos)}"'
            f' axis="{_fmt(model.axis[j])}" stiffness="{float(model.stiffness[j])!r}"'
            f' springref="{float(model.rest[j])!r}" damping="{float(model.damping[j])!r}" armature="0"'
            ' frictionloss="0" limited="false"/>'
        )
    mass, I, _ = _inertial(model, i)
    full = (I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2])
    lines.append(
        f'{pad}  <inertial mass="{mass!r}" pos="{_fmt(body.offset + model.com[i])}" fullinertia="{_fmt(full)}"/>'
    )
    lines += _geoms_xml(model, bodies, body, sites, radius, pad + "  ")
    lines += [
        f'{pad}  <site name={quoteattr(site)} pos="{_fmt(body.offset + model.frames[site][1])}"/>'
        for site in sites
        if model.frames[site][0] == i
    ]
    return lines


def _actuators_xml(model: Model, opts: _Options) -> list[str]:
    if not opts.driven:
        return []
    lines = ["  <actuator>"]
    for j in opts.driven:
        joint = quoteattr(model.names[j])
        lines.append(
            f'    <general name={joint} joint={joint} gaintype="fixed" gainprm="1" biastype="affine"'
            f' biasprm="0 {-opts.kp!r} {-opts.kv!r}" ctrllimited="false" forcelimited="false"/>'
        )
    return lines + ["  </actuator>"]


def _keyframe_xml(model: Model, opts: _Options) -> list[str]:
    if opts.initial is None:
        return []
    q, qd = opts.initial
    order = depth_first_order(model)
    ctrl = opts.kp * q[list(opts.driven)] + opts.kv * qd[list(opts.driven)]
    ctrl_attr = f' ctrl="{_fmt(ctrl)}"' if opts.driven else ""
    return [
        "  <keyframe>",
        f'    <key name="initial" qpos="{_fmt(q[order])}" qvel="{_fmt(qd[order])}"{ctrl_attr}/>',
        "  </keyframe>",
    ]


def _header(model: Model, bodies: list[_MjBody], opts: _Options) -> list[str]:
    """The comment lines saying what the file is."""
    merged = [model.names[j] for b in bodies for j in b.joints[:-1]]
    standins = [model.names[b.last] for b in bodies if _inertial(model, b.last)[2]]
    hinges = int(np.sum(model.kind == JointKind.REVOLUTE))
    text = [
        f"rfemb {__version__}: MJCF export of an rfemb joint-coordinate tree (robot + rigid finite elements).",
        (
            f"{model.n} rfemb bodies in {len(bodies)} MuJoCo bodies; {model.n} joints ({hinges} hinge, "
            f"{model.n - hinges} slide); sites (rfemb frames): {', '.join(opts.sites) or 'none'}."
        ),
        "SI units, angles in rad. qpos = 0 is rfemb's q = 0; body frames are parallel to the world there.",
        (
            "Joint spring-dampers: stiffness, damping, springref = rfemb's k, c, rest "
            "(qfrc_passive = -k (q - rest) - c q'). Geoms only draw the tree: no mass, no contacts."
        ),
        (
            f"MuJoCo body 'b_NAME' holds rfemb body NAME; massless connectors merged into their only child "
            f"(exact): {', '.join(merged) or 'none'}."
        ),
        (
            f"Stand-in inertials (mass >= {TINY_MASS:g} kg, inertia + {TINY_INERTIA:g} kg m2; MuJoCo refuses "
            f"massless moving bodies): {', '.join(standins) or 'none'}."
        ),
    ]
    if opts.driven:
        text.append(
            f"Driven joints: one actuator each, force = kp (q_ref - q) + kv (q'_ref - q'), kp = {opts.kp:g}, "
            f"kv = {opts.kv:g}; drive them with ctrl = kp q_ref + kv q'_ref. rfemb's exact drives "
            "(prescribed q_d(t)) are not exported."
        )
    else:
        text.append("Prescribed drives are not exported: every joint is free (add actuators to drive the robot).")
    if opts.initial is not None:
        text.append(
            "Keyframe 'initial': the start state given to the exporter, with the actuators' matching ctrl "
            "(mj_resetDataKeyframe)."
        )
    wrapped = [w for line in text for w in textwrap.wrap(line.replace("--", "- -"), 96, subsequent_indent="  ")]
    return ["  <!--", *(f"    {line}" for line in wrapped), "  -->"]
