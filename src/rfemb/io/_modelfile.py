"""Model files: a robot, its beams, drives and settings in one TOML file.

The format is described key by key in docs/model-format.md. :func:`load_scenario` reads a
file (or a shipped model by name), applies key-path overrides, validates everything and
returns a :class:`rfemb.analysis.Scenario` that every command (simulate, modes, sweep,
optimize, study) runs. Every problem raises :class:`rfemb._errors.ModelFileError`, one
line naming the file, the key path, what was found and what was expected.
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

import numpy as np

from rfemb._errors import ModelError, ModelFileError
from rfemb._validate import inertia_problem
from rfemb.analysis import Scenario, with_first_mode_ratio
from rfemb.analysis._scenario import SETTLE, WINDOW_DELAY
from rfemb.integrate._methods import METHODS, energy_rule_error
from rfemb.io._schema import REQUIRED, Section, apply_overrides, did_you_mean, read_limited, read_toml
from rfemb.io._urdf import MAX_URDF_BYTES
from rfemb.model import (
    CrossSection,
    Locked,
    TreeBuilder,
    add_beam,
    axis_symmetric_inertia,
    beam_from_elements,
    beam_from_physics,
    braking_profile,
)

__all__ = ["FORMAT", "SHIPPED_DIR", "load_scenario", "shipped_models"]

FORMAT = 1
"""Version of the model-file format this module reads."""

SHIPPED_DIR = Path(__file__).parent / "models"
"""Folder of the shipped model files (and robots/ with their URDF files)."""

SHIPPED_PREFIX = "rfemb:"
"""A path starting with this prefix names a file in :data:`SHIPPED_DIR`."""

TOP = (
    "format",
    "name",
    "description",
    "gravity",
    "robot",
    "joints",
    "masses",
    "frames",
    "beams",
    "braking",
    "drives",
    "simulation",
    "outputs",
    "measurement",  # how a robot log's torque signal sees the beam (rfemb.validation.measurement_of)
)
MEASUREMENT = ("filter_time_constant", "filter_gain")
"""The keys of ``[measurement]``: how a robot log's torque signal sees the beam (rfemb.validation)."""
JOINT = ("name", "type", "parent", "axis", "origin", "stiffness", "damping", "rest", "mass", "com", "inertia")
PART = ("body", "mass", "com", "inertia")
FRAME = ("name", "body", "position")
ROBOT = ("urdf", "origin", "prefix")
BEAM = (
    "name",
    "parent",
    "origin",
    "axis",
    "bending_axis",
    "rfe",
    "root",
    "tip_frame",
    "length",
    "sections",
    "E",
    "density",
    "diameter",
    "section",
    "G",
    "poisson",
    "shear_coefficient",
    "inertia",
    "elements",
    "damping",
    "stiffness_scale",
    "tip_mass",
)
PHYSICS = ("sections", "E", "density", "diameter", "section", "G", "poisson", "shear_coefficient", "inertia")
ELEMENTS = ("sde_positions", "masses", "perpendicular", "axial", "stiffness")
DAMPING = ("per_sde", "loss_time", "material", "first_mode_ratio")
BRAKING = ("time", "equivalent_time")
DRIVE = ("joint", "type", "speed", "start", "value", "breaks", "coefficients", "t", "q", "speed_start", "speed_end")
DRIVE_KEYS = {
    "braking": ("speed", "start"),
    "locked": ("value",),
    "polynomial": ("breaks", "coefficients"),
    "tabulated": ("t", "q", "speed_start", "speed_end"),
}
SIMULATION = ("t_end", "settle", "method", "rtol", "atol", "step_tol", "energy_tol", "max_wall", "max_evaluations")
OUTPUTS = ("tip_frame", "vertical", "residual_joints", "loads_at", "gripper")
RFE_VARIANTS = ("planar", "spatial", "classical")
MAX_SECTIONS = 1000
"""Most sections of a beam, from physics or element data (a simulation's cost grows as sections²)."""
MAX_JOINTS = 10_000
"""Most joints of the whole model, SDE joints included (a 1000-section classical beam has 6000)."""
MAX_DRIVE_PIECES = 10_000
"""Most pieces of a polynomial or tabulated drive (the integrator restarts at every breakpoint)."""
MAX_DRIVE_DEGREE = 15
"""Highest degree of a polynomial drive's pieces."""
MAX_SETTLE = 100.0
"""s, the longest simulated time after the stop (samples are kept in memory)."""


def shipped_models() -> dict[str, Path]:
    """Shipped model files by name (file stem), e.g. "planar" -> .../models/planar.toml."""
    return {p.stem: p for p in sorted(SHIPPED_DIR.glob("*.toml"))}


def resolve_source(source) -> tuple[Path, str]:
    """(path, label) of a shipped model name or a model file path; ModelError if neither."""
    shipped = shipped_models()
    if isinstance(source, str) and source in shipped:
        return shipped[source], source
    path = Path(source)
    if path.is_file():
        return path, str(source)
    names = ", ".join(shipped)
    if path.exists() and not path.is_dir():
        raise ModelError(
            f"model {str(source)!r} is not a regular file (a device or a pipe?); expected a model file (.toml)"
        )
    if path.is_dir():
        raise ModelError(
            f"model {str(source)!r} is a directory; expected a model file (.toml) or a shipped model ({names})"
        )
    if path.suffix == "" and not path.parent.name:
        raise ModelError(
            f"unknown model {str(source)!r}{did_you_mean(str(source), shipped)}; expected a shipped model "
            f"({names}) or a model file path"
        )
    raise ModelError(f"model file {str(source)!r} does not exist (shipped models: {names})")


def load_scenario(source, overrides=None) -> Scenario:
    """The scenario a model file describes.

    Args:
      source: a shipped model's name ("planar", "spatial", ... see :func:`shipped_models`)
        or the path of a model file.
      overrides: {key path: value}, set in the document before it is validated, e.g.
        ``{"braking.time": 0.47, "beams[0].damping": {"per_sde": 5.0}}``.

    Returns:
      The :class:`Scenario`, with `source`, `source_sha256` (of the file and every file it
      references) and `parameters` ({"model": the document with the overrides applied,
      "overrides": ...}).
    """
    path, label = resolve_source(source)
    document, raw = read_toml(path, label)
    document = apply_overrides(document, overrides, label)
    digest = hashlib.sha256(raw)
    scenario = _Reader(document, label, path.parent, digest).scenario()
    return dataclasses.replace(
        scenario,
        source=label,
        source_sha256=digest.hexdigest(),
        parameters={"model": document, "overrides": dict(overrides or {})},
    )


class _Places:
    """Names of bodies: "base", joints of the builder, links of a URDF robot."""

    def __init__(self, builder: TreeBuilder, robot=None):
        self.builder, self.robot = builder, robot

    def known(self) -> list[str]:
        links = list(self.robot.links) if self.robot is not None else []
        return ["base"] + [self.builder.name_of(i) for i in range(self.builder.n)] + links

    def has(self, name: str) -> bool:
        return name in self.known()

    def point(self, section: Section, key: str, name: str, position) -> tuple[int, np.ndarray]:
        """(body index, position in that body's frame) of a point given in `name`'s frame."""
        self._check(section, key, name)
        if name == "base":
            return -1, np.asarray(position, dtype=float)
        if self._is_link(name):
            body, where = self.robot.point(name, position)
            return int(body), np.asarray(where, dtype=float)
        return self.builder.body_index(name), np.asarray(position, dtype=float)

    def direction(self, name: str, vector) -> np.ndarray:
        """A direction given in `name`'s frame, in the base frame (= body frames at q = 0)."""
        return self.rotation(name) @ np.asarray(vector, dtype=float)

    def rotation(self, name: str) -> np.ndarray:
        """(3, 3) from `name`'s frame to the base frame at q = 0 (identity but for URDF links)."""
        return self.robot.placement(name).rotation if self._is_link(name) else np.eye(3)

    def _is_link(self, name: str) -> bool:
        """A URDF link's name (joint names of the builder take precedence)."""
        return (
            self.robot is not None
            and name in self.robot.links
            and name not in {self.builder.name_of(i) for i in range(self.builder.n)}
        )

    def _check(self, section: Section, key: str, name: str) -> None:
        if not self.has(name):
            raise section.error(
                key,
                f'unknown body {name!r}{did_you_mean(name, self.known())}; expected "base", '
                "a joint name or a URDF link name",
            )


def measurement_filter(sec: Section) -> tuple[float, float]:
    """(time constant s, gain) of a ``[measurement]`` table; (0, 1), no filter, when it is empty.

    Args:
      sec: the table (:data:`MEASUREMENT` keys).
    """
    time_constant = sec.number("filter_time_constant", 0.0, unit="time", low=0.0, high=10.0)
    return time_constant, sec.number("filter_gain", 1.0, low=0.0, strict=True, high=10.0)


class _Reader:
    """Builds a scenario from a validated document (one instance per load)."""

    def __init__(self, document: dict, file: str, folder: Path, digest):
        self.file, self.folder, self.digest = file, folder, digest
        self.top = Section(document, file, "", TOP)

    def scenario(self) -> Scenario:
        top = self.top
        version = top.number("format", FORMAT, integer=True)
        if version != FORMAT:
            raise top.error("format", f"found {version}; expected {FORMAT} (this rfemb reads format {FORMAT})")
        name = top.string("name", Path(self.file).stem)
        top.string("description", "")
        self.builder = TreeBuilder(gravity=top.vector("gravity", (0.0, 0.0, -9.81)))
        self.places = _Places(self.builder, self._robot())
        self._joints()
        self._parts()
        beams = [self._beam(sec, i) for i, sec in enumerate(top.sections("beams", BEAM))]
        self._frames()
        model = self._built(top, None, self.builder.compile)
        drives, timing = self._drives(model, beams)
        t_end, solver = self._simulation(timing["t_stop"])
        measurement_filter(top.section("measurement", MEASUREMENT))  # checked on loading, used by rfemb.validation
        model = self._ratio_damping(model, beams, drives, timing["t_stop"])
        return self._assemble(name, model, drives, timing, t_end, solver, beams)

    # -- robot -------------------------------------------------------------------------------
    def _robot(self):
        if "robot" not in self.top:
            return None
        sec = self.top.section("robot", ROBOT)
        from rfemb.io._urdf import add_urdf

        path = self._referenced(sec, "urdf")
        return self._built(
            sec,
            "urdf",
            add_urdf,
            self.builder,
            path,
            origin=sec.vector("origin", (0.0, 0.0, 0.0), unit="length"),
            prefix=sec.string("prefix", ""),
        )

    def _referenced(self, sec: Section, key: str) -> Path:
        """A file named by `key`: relative to the model file, or "rfemb:..." shipped; hashed."""
        text = sec.string(key)
        path = SHIPPED_DIR / text[len(SHIPPED_PREFIX) :] if text.startswith(SHIPPED_PREFIX) else self.folder / text
        try:
            raw = read_limited(path, MAX_URDF_BYTES)
        except OSError as err:
            raise sec.error(
                key,
                f"cannot read {text!r} ({err.strerror or err}); expected a file relative to the "
                f'model file, or "{SHIPPED_PREFIX}robots/..." for a shipped one',
            ) from None
        if raw is None:
            raise sec.error(
                key, f"{text!r} is larger than {MAX_URDF_BYTES} bytes; expected a URDF file of at most 16 MiB"
            )
        self.digest.update(raw)
        return path

    def _built(self, sec: Section, key: str | None, build, *args, **kwargs):
        """`build(*args, **kwargs)`, its ModelError re-raised naming the file and key path."""
        try:
            return build(*args, **kwargs)
        except ModelFileError:
            raise
        except ModelError as err:
            raise sec.error(key, str(err)) from None

    # -- joints, parts, frames -------------------------------------------------------------------
    def _joints(self) -> None:
        pending = self.top.sections("joints", JOINT)
        names = [sec.string("name") for sec in pending]
        for sec, name in zip(pending, names):
            if names.count(name) > 1 or self.places.has(name):
                raise sec.error("name", f"found {name!r} again; expected a unique joint name")
        while pending:
            ready = [sec for sec in pending if self.places.has(sec.string("parent", "base"))]
            if not ready:
                raise self._parent_problem(pending, names)
            for sec in ready:
                self._joint(sec)
            pending = [sec for sec in pending if sec not in ready]

    def _parent_problem(self, pending, names) -> ModelFileError:
        """Unknown parent (with a suggestion) or a cycle among the remaining joints."""
        parents = {sec.string("name"): sec.string("parent", "base") for sec in pending}
        for sec in pending:
            parent = parents[sec.string("name")]
            if parent not in names:
                return sec.error(
                    "parent",
                    f"unknown parent {parent!r}{did_you_mean(parent, self.places.known() + names)}; "
                    'expected "base", a joint name or a URDF link name',
                )
        start = pending[0].string("name")
        cycle, node = [start], parents[start]
        while node not in cycle:
            cycle.append(node)
            node = parents[node]
        cycle = cycle[cycle.index(node) :] + [node]
        return pending[0].error("parent", f'cyclic parents: {" -> ".join(cycle)}; expected a tree rooted at "base"')

    def _joint(self, sec: Section) -> None:
        kind = sec.string("type", choices=("revolute", "prismatic"))
        parent = sec.string("parent", "base")
        body, origin = self.places.point(sec, "parent", parent, sec.vector("origin", (0.0, 0.0, 0.0), unit="length"))
        axis = self.places.direction(parent, sec.vector("axis", axis=True))
        add = self.builder.revolute if kind == "revolute" else self.builder.prismatic
        unit = "angle" if kind == "revolute" else "length"
        joint = self._built(
            sec,
            None,
            add,
            sec.string("name"),
            parent=None if body < 0 else body,
            axis=axis,
            origin=origin,
            stiffness=sec.number("stiffness", 0.0, low=0.0),
            damping=sec.number("damping", 0.0, low=0.0),
            rest=sec.number("rest", 0.0, unit=unit),
        )
        if "mass" in sec:
            self._part(sec, joint, sec.vector("com", (0.0, 0.0, 0.0), unit="length"), np.eye(3))  # its own body frame
        else:
            for key in ("com", "inertia"):
                if key in sec:
                    raise sec.error(key, "given without `mass`; expected `mass` (kg) with it")

    def _part(self, sec: Section, body: int, com, rotation) -> None:
        """Add the part of `sec` (mass, com, inertia; `rotation` maps its axes to the base's)."""
        mass = sec.number("mass", unit="mass", low=0.0, strict=True)
        inertia = rotation @ self._inertia(sec, mass) @ rotation.T
        self._built(sec, "inertia", self.builder.add_mass, body, mass=mass, com=com, inertia=inertia)

    def _inertia(self, sec: Section, mass: float) -> np.ndarray:
        """(3, 3) kg·m² about the COM of a part of `mass` kg: a 3 × 3 array, [Ixx, Iyy, Izz],
        [Ixx, Iyy, Izz, Ixy, Ixz, Iyz], or {transverse, axial, axis}; checked by
        :func:`rfemb._validate.inertia_problem` when given."""
        if "inertia" not in sec:
            return np.zeros((3, 3))
        value = sec.raw("inertia")
        if isinstance(value, dict):
            rod = sec.section("inertia", ("transverse", "axial", "axis"), optional=False)
            tensor = axis_symmetric_inertia(
                rod.number("transverse", low=0.0), rod.number("axial", low=0.0), rod.vector("axis", axis=True)
            )
        else:
            arr = sec.array("inertia")
            if arr.shape == (3,):
                tensor = np.diag(arr)
            elif arr.shape == (6,):
                xx, yy, zz, xy, xz, yz = arr
                tensor = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
            elif arr.shape == (3, 3):
                tensor = arr
            else:
                raise sec.error(
                    "inertia",
                    f"found shape {arr.shape}; expected [[3 × 3]], [Ixx, Iyy, Izz], "
                    "[Ixx, Iyy, Izz, Ixy, Ixz, Iyz] or {transverse, axial, axis}",
                )
        problem = inertia_problem(mass, tensor)
        if problem:
            raise sec.error("inertia", problem)
        return tensor

    def _parts(self) -> None:
        for sec in self.top.sections("masses", PART):
            body, com = self._on_moving_body(sec, "body", "com")
            self._part(sec, body, com, self.places.rotation(sec.string("body")))

    def _frames(self) -> None:
        for sec in self.top.sections("frames", FRAME):
            body, where = self._on_moving_body(sec, "body", "position")
            self._built(sec, "name", self.builder.add_frame, sec.string("name"), body, where)

    def _on_moving_body(self, sec: Section, body_key: str, point_key: str) -> tuple[int, np.ndarray]:
        """(body index, point in its frame) of `sec`'s body and point, the body a moving one."""
        name = sec.string(body_key)
        body, point = self.places.point(sec, body_key, name, sec.vector(point_key, (0.0, 0.0, 0.0), unit="length"))
        if body < 0:
            raise sec.error(body_key, f"found {name!r}, which does not move; expected a moving body")
        return body, point

    # -- beams ---------------------------------------------------------------------------------
    def _beam(self, sec: Section, index: int):
        name = sec.string("name", "beam" if index == 0 else f"beam{index + 1}")
        parent = sec.string("parent")
        body, origin = self._on_moving_body(sec, "parent", "origin")
        variant = sec.string("rfe", "planar", choices=RFE_VARIANTS)
        beam, ratio = self._beam_data(sec, variant)
        attached = self._built(
            sec,
            None,
            add_beam,
            self.builder,
            beam,
            parent=body,
            origin=origin,
            axis=self.places.direction(parent, sec.vector("axis", "x", axis=True)),
            bending_axis=self.places.direction(parent, sec.vector("bending_axis", "z", axis=True)),
            variant=variant,
            root=sec.string("root", "merge", choices=("merge", "omit")),
            name=name,
            tip_frame=sec.string("tip_frame", f"{name}.tip"),
        )
        if self.builder.n > MAX_JOINTS:
            raise sec.error(
                None, f"the model reaches {self.builder.n} joints with this beam; expected at most {MAX_JOINTS}"
            )
        tip_mass = sec.number("tip_mass", 0.0, unit="mass", low=0.0)
        if tip_mass > 0.0:
            tip_body, at = self.builder.frame_location(attached.tip_frame)
            self.builder.add_mass(tip_body, mass=tip_mass, com=at)
        dofs = ("bend1", "bend2") if variant == "spatial" else ("bend1",)
        residual = [self.builder.name_of(int(attached.joints_of(d)[0])) for d in dofs]
        return _BeamInfo(sec, attached, variant, ratio, body, residual)

    def _beam_data(self, sec: Section, variant: str):
        """(RFEBeam, first-mode damping ratio target or None)."""
        length = sec.number("length", unit="length", low=0.0, strict=True)
        if "elements" in sec:
            extra = [k for k in PHYSICS if k in sec]
            if extra:
                raise sec.error(
                    extra[0], "given with [elements]; expected either physics keys or element data, not both"
                )
            beam = self._elements(sec, length, variant)
        else:
            beam = self._physics(sec, length, variant)
        damping = sec.section("damping", DAMPING, optional=False)
        given = [k for k in DAMPING if k in damping]
        if len(given) != 1:
            raise damping.error(None, f"found {given or 'no keys'}; expected exactly one of: {', '.join(DAMPING)}")
        beam, target = self._damped(sec, damping, given[0], beam)
        scale = sec.number("stiffness_scale", 1.0, low=0.0, strict=True)
        return self._built(sec, "stiffness_scale", _scaled, beam, scale), target

    def _physics(self, sec: Section, length: float, variant: str):
        sections = sec.number("sections", integer=True)
        if not 1 <= sections <= MAX_SECTIONS:
            raise sec.error("sections", f"found {sections}; expected an integer from 1 to {MAX_SECTIONS}")
        if ("diameter" in sec) == ("section" in sec):
            raise sec.error(
                "diameter", "expected exactly one of `diameter` (m) and `section` (a table {area, I1, I2, J})"
            )
        section = None
        if "section" in sec:
            s = sec.section("section", ("area", "I1", "I2", "J"), optional=False)
            section = CrossSection(*(s.number(k, low=0.0, strict=True) for k in ("area", "I1", "I2", "J")))
        inertia = sec.string(
            "inertia", "solid" if variant == "classical" else "thin-rod", choices=("thin-rod", "solid")
        )
        options = {
            "G": sec.number("G", None, unit="pressure", low=0.0, strict=True),
            "poisson": sec.number("poisson", None, low=-1.0, strict=True, high=0.5),
            "shear_coefficient": sec.number("shear_coefficient", None, low=0.0, strict=True),
        }
        return self._built(
            sec,
            None,
            beam_from_physics,
            length,
            sections,
            E=sec.number("E", unit="pressure", low=0.0, strict=True),
            density=sec.number("density", unit="density", low=0.0, strict=True),
            section=section,
            diameter=sec.number("diameter", None, unit="length", low=0.0, strict=True) if section is None else None,
            inertia=inertia,
            **options,
        )

    def _elements(self, sec: Section, length: float, variant: str):
        el = sec.section("elements", ELEMENTS, optional=False)
        positions = el.array("sde_positions", shape=(None,), unit="length")
        if positions.size < 1:
            raise el.error("sde_positions", "found an empty array; expected at least 1 SDE (section)")
        if variant == "classical":
            raise sec.error(
                "rfe",
                'found "classical" with [elements]; expected a beam from physics for classical RFE '
                "(it needs E, G and the section to set the axial, shear and torsion springs)",
            )
        m = positions.size
        if m > MAX_SECTIONS:
            raise el.error("sde_positions", f"found {m} SDEs; expected at most {MAX_SECTIONS} (sections)")
        data = {key: el.array(key) for key in ("masses", "perpendicular", "axial")}
        for key, arr in data.items():
            shapes = ((m + 1,), (m + 1, 2)) if key == "perpendicular" else ((m + 1,),)
            if arr.shape not in shapes:
                raise el.error(
                    key,
                    f"found shape {arr.shape}; expected {m + 1} values (RFE_0..RFE_{m})"
                    + (f" or {m + 1} × 2" if len(shapes) > 1 else ""),
                )
        stiffness = el.array("stiffness")
        if stiffness.shape not in ((), (m,), (m, 2)):
            raise el.error("stiffness", f"found shape {stiffness.shape}; expected a number, {m} values or {m} × 2")
        return self._built(
            sec,
            "elements",
            beam_from_elements,
            length=length,
            sde_positions=positions,
            stiffness=stiffness,
            damping=0.0,
            **data,
        )

    def _damped(self, sec: Section, damping: Section, kind: str, beam):
        """(beam with its damping set, target ratio or None) for one `damping` form."""
        k = beam.stiffness
        if kind == "per_sde":
            c = damping.array("per_sde")
            if (c < 0).any():
                raise damping.error("per_sde", f"found {c.tolist()}; expected values ≥ 0")
            try:
                c = np.broadcast_to(c if c.ndim != 1 else c[:, None], k.shape)
            except ValueError:
                raise damping.error(
                    "per_sde", f"found shape {c.shape}; expected a number, {k.shape[0]} values or {k.shape[0]} × 2"
                ) from None
            return _with_damping(beam, c), None
        if kind == "loss_time":
            return _with_loss_time(beam, damping.number("loss_time", unit="time", low=0.0)), None
        if kind == "material":
            if "E" not in sec:
                raise damping.error(
                    "material",
                    "found a beam from element data; expected a beam from physics (E) for "
                    "material damping, or use `loss_time` (s)",
                )
            E = sec.number("E", unit="pressure")
            return _with_loss_time(beam, damping.number("material", low=0.0) / E), None
        ratio = damping.number("first_mode_ratio", low=0.0, strict=True, high=0.99)
        return _with_loss_time(beam, 0.0), ratio

    def _ratio_damping(self, model, beams, drives, t_stop):
        """Set the loss time τ shared by the beams that ask for a first-mode damping ratio
        (:func:`rfemb.analysis.with_first_mode_ratio`)."""
        targets = [b for b in beams if b.ratio is not None]
        if not targets:
            return model
        if len({b.ratio for b in targets}) > 1:
            raise targets[1].section.error(
                "damping.first_mode_ratio",
                "differs between beams; expected one first-mode damping ratio for the whole system",
            )
        joints = np.concatenate([b.attached.sde_joints.ravel() for b in targets])
        try:
            return with_first_mode_ratio(model, drives, t_stop, joints, targets[0].ratio)
        except ModelError as err:
            raise targets[0].section.error("damping.first_mode_ratio", str(err)) from None

    # -- drives and timing --------------------------------------------------------------------
    def _drives(self, model, beams):
        sections = self.top.sections("drives", DRIVE)
        braking = self.top.section("braking", BRAKING) if "braking" in self.top else None
        sde = {int(j) for b in beams for j in b.attached.sde_joints.ravel()}
        drives, braked, seen = {}, [], set()
        for sec in sections:
            name = sec.string("joint")
            if name not in model.names:
                raise sec.error(
                    "joint",
                    f"unknown joint {name!r}{did_you_mean(name, model.names)}; expected one of "
                    f"the model's joints ({', '.join(model.names[:8])}{', ...' if model.n > 8 else ''})",
                )
            j = model.names.index(name)
            if j in sde:
                raise sec.error("joint", f"found {name!r}, a beam SDE joint (always free); expected a robot joint")
            if j in seen:
                raise sec.error("joint", f"found a second drive for {name!r}; expected one drive per joint")
            seen.add(j)
            kind = sec.string("type", choices=tuple(DRIVE_KEYS))
            stray = [k for k in DRIVE if k not in ("joint", "type") + DRIVE_KEYS[kind] and k in sec]
            if stray:
                raise sec.error(stray[0], f"not a key of a {kind!r} drive; expected: {', '.join(DRIVE_KEYS[kind])}")
            unit = "angle" if model.is_revolute[j] else "length"
            if kind == "braking":
                speed = "angular speed" if model.is_revolute[j] else "linear speed"
                braked.append((j, sec.number("speed", unit=speed), sec.number("start", 0.0, unit=unit), sec))
                continue
            drives[j] = self._built(sec, None, self._drive, sec, kind, bool(model.is_revolute[j]))
        timing = {"braking_time": None, "equivalent_time": None, "t_brake": 0.0}
        if braked:
            if braking is None:
                raise braked[0][3].error(
                    "type",
                    'found "braking" without a [braking] table; expected [braking] '
                    "with `time` and `equivalent_time` (s)",
                )
            drives |= self._braking(braking, braked, timing)
        elif braking is not None:
            raise braking.error(
                None,
                "found [braking] (in the file, or from an override such as --braking) but no "
                'drive of type "braking"; expected both or neither',
            )
        ends = [max(d.breakpoints) for d in drives.values() if d.breakpoints]
        starts = [min(d.breakpoints) for d in drives.values() if d.breakpoints]
        timing["t_stop"] = max(ends, default=0.0)
        if not braked:
            timing["t_brake"] = min(starts, default=0.0)
        return drives, timing

    def _braking(self, braking: Section, braked, timing) -> dict:
        t_eq = braking.number("equivalent_time", unit="time", low=0.0, strict=True)
        dt = braking.number("time", unit="time", low=0.0, strict=True)
        if dt > 2.0 * t_eq:
            raise braking.error(
                "time",
                f"found {dt:g} s, longer than the motion allows; expected 0 < time ≤ "
                f"2·equivalent_time = {2 * t_eq:g} s (braking starts at equivalent_time - time/2 ≥ 0)",
            )
        profile = braking_profile(
            [w for _, w, _, _ in braked], dt, equivalent_time=t_eq, starts=[s for _, _, s, _ in braked]
        )
        timing.update(braking_time=dt, equivalent_time=t_eq, t_brake=profile[0].t_brake)
        return {j: d for (j, *_), d in zip(braked, profile)}

    def _drive(self, sec: Section, kind: str, revolute: bool):
        """A locked, polynomial or tabulated drive (units of a revolute or prismatic joint)."""
        unit, speed = ("angle", "angular speed") if revolute else ("length", "linear speed")
        if kind == "locked":
            return Locked(sec.number("value", 0.0, unit=unit))
        from rfemb.model import Piecewise

        if kind == "polynomial":
            breaks = _pieces(sec, "breaks")
            if breaks.size < 2:
                raise sec.error("breaks", f"found {breaks.size} breakpoint(s); expected at least 2 (one piece)")
            coefficients = sec.array("coefficients", shape=(breaks.size - 1, None))
            if coefficients.shape[1] > MAX_DRIVE_DEGREE + 1:
                raise sec.error(
                    "coefficients",
                    f"found {coefficients.shape[1]} coefficients per piece; expected at most "
                    f"{MAX_DRIVE_DEGREE + 1} (degree ≤ {MAX_DRIVE_DEGREE})",
                )
            return Piecewise.polynomial(breaks, coefficients[:, ::-1].T)  # ascending powers per piece -> SciPy's
        return Piecewise.tabulated(
            _pieces(sec, "t"),
            sec.array("q", shape=(None,), unit=unit),
            speed_start=sec.number("speed_start", 0.0, unit=speed),
            speed_end=sec.number("speed_end", 0.0, unit=speed),
        )

    def _simulation(self, t_stop: float) -> tuple[float, dict]:
        """(t_end s, solver options) of [simulation]."""
        sim = self.top.section("simulation", SIMULATION)
        settle = sim.number("settle", SETTLE, unit="time", low=WINDOW_DELAY, strict=True, high=MAX_SETTLE)
        t_end = sim.number("t_end", t_stop + settle, unit="time")
        if not t_stop + WINDOW_DELAY < t_end <= t_stop + MAX_SETTLE:
            raise sim.error(
                "t_end",
                f"found {t_end:g} s; expected more than the stop ({t_stop:g} s) + {WINDOW_DELAY} s "
                f"and at most the stop + {MAX_SETTLE:g} s",
            )
        solver = {
            "method": sim.string("method", "modal", choices=METHODS),
            "rtol": sim.number("rtol", 1e-6, low=0.0, strict=True),
            "atol": sim.number("atol", 1e-8, low=0.0, strict=True),
        }
        if "step_tol" in sim:  # else the modal step rule's default
            solver["step_tol"] = sim.number("step_tol", low=0.0, strict=True)
        if "energy_tol" in sim:  # modal-radau's energy step rule
            if energy_rule_error(solver["method"]) is not None:
                raise sim.error("energy_tol", energy_rule_error(solver["method"]))
            solver["energy_tol"] = sim.number("energy_tol", low=0.0, strict=True)
        if "max_wall" in sim:  # else simulate's finite default budget
            solver["max_wall"] = sim.number("max_wall", unit="time", low=0.0, strict=True)
        if "max_evaluations" in sim:
            solver["max_evaluations"] = sim.number("max_evaluations", integer=True, low=1)
        return t_end, solver

    # -- outputs ---------------------------------------------------------------------------------
    def _assemble(self, name, model, drives, timing, t_end, solver, beams) -> Scenario:
        out = self.top.section("outputs", OUTPUTS)
        first = beams[0] if beams else None
        tip = out.string("tip_frame", first.attached.tip_frame if first else REQUIRED)
        if tip not in model.frames:
            raise out.error(
                "tip_frame",
                f"unknown frame {tip!r}{did_you_mean(tip, model.frames)}; expected one of: {', '.join(model.frames)}",
            )
        residual = self._joint_list(out, "residual_joints", model, first.residual if first else REQUIRED)
        gripper = self._joint_list(out, "gripper", model, [model.names[first.body]] if first else REQUIRED, single=True)
        loads = self._joint_list(out, "loads_at", model, [])
        up = "xyz"[int(np.argmax(np.abs(model.gravity)))] if np.any(model.gravity) else "z"
        vertical = out.string("vertical", up, choices=("x", "y", "z"))
        driven = [model.names[j] for j in residual if j in drives]
        if driven:
            raise out.error("residual_joints", f"found driven joint {driven[0]!r}; expected free (beam) joints")
        rfe = "classical" if first is not None and first.variant == "classical" else "modified"
        return Scenario(
            name,
            model,
            drives,
            timing["braking_time"],
            float(model.damping[residual[0]]),
            timing["t_brake"],
            timing["t_stop"],
            t_end,
            "xyz".index(vertical),
            tuple(residual),
            tip,
            gripper[0],
            timing["equivalent_time"],
            rfe=rfe,
            beam=first.attached if first else None,
            solver=solver,
            loads_at=tuple(loads),
        )

    def _joint_list(self, out: Section, key: str, model, default, *, single=False) -> list[int]:
        """Joint indices named by `key`: a list of joint names (one name when `single`)."""
        if key not in out and default is REQUIRED:
            raise out.error(key, "missing; this key is required when the model has no beam")
        names = out.raw(key, default)
        names = [names] if single and isinstance(names, str) else names
        expected = "a joint name" if single else "a list of joint names"
        if not isinstance(names, list) or not all(isinstance(n, str) for n in names) or (single and len(names) != 1):
            raise out.error(key, f"found {names!r}; expected {expected}")
        if key == "residual_joints" and not names:
            raise out.error(key, "found an empty list; expected at least one joint name")
        for name in names:
            if name not in model.names:
                raise out.error(
                    key, f"unknown joint {name!r}{did_you_mean(name, model.names)}; expected {expected} of the model"
                )
        return [model.names.index(n) for n in names]


def _pieces(sec: Section, key: str) -> np.ndarray:
    """The breakpoints (s) of a drive at `key`, at most :data:`MAX_DRIVE_PIECES` pieces."""
    breaks = sec.array(key, shape=(None,), unit="time")
    if breaks.size > MAX_DRIVE_PIECES + 1:
        raise sec.error(key, f"found {breaks.size - 1} pieces; expected at most {MAX_DRIVE_PIECES}")
    return breaks


@dataclasses.dataclass(frozen=True)
class _BeamInfo:
    """A beam as added: its table, placement, variant, first-mode damping target (or None),
    the body that clamps it and the names of its SDE 1 bending joints."""

    section: Section
    attached: object
    variant: str
    ratio: float | None
    body: int
    residual: list


def _with_damping(beam, bending):
    """`beam` with bending damping (m, 2) and the other DOFs damped with the same loss time."""
    tau = bending[:, 0] / beam.stiffness[:, 0]  # every SDE stiffness is > 0 (RFEBeam)
    extra = {}
    if beam.classical:
        extra = {
            "axial_damping": tau * beam.axial_stiffness,
            "shear_damping": tau[:, None] * beam.shear_stiffness,
            "torsion_damping": tau * beam.torsion_stiffness,
        }
    return dataclasses.replace(beam, damping=np.array(bending, dtype=float), **extra)


def _with_loss_time(beam, tau: float):
    """`beam` with every spring damped by c = τ·k (Kelvin-Voigt, stiffness-proportional)."""
    return _with_damping(beam, tau * beam.stiffness)


def _scaled(beam, scale: float):
    """`beam` with every SDE stiffness times `scale` (the damping is kept as given)."""
    if scale == 1.0:
        return beam
    extra = {}
    if beam.classical:
        extra = {k: scale * getattr(beam, k) for k in ("axial_stiffness", "shear_stiffness", "torsion_stiffness")}
    return dataclasses.replace(beam, stiffness=scale * beam.stiffness, **extra)
