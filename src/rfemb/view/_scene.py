"""The 3D scene in viser: links, rigid elements, frames, tip trace and a caption, updated per sample.

One batched mesh holds every link (unit cylinders scaled to their length), one every rigid
element of the beam (a unit cylinder or box scaled to the element's length and the real
cross-section), so that a new instant is one message per kind of part.
"""

from __future__ import annotations

import numpy as np

from rfemb.view._layout import Layout
from rfemb.view._motion import Motion
from rfemb.view._poses import Poses, quaternions

__all__ = ["Drawing", "BEAM_COLOR", "ROBOT_COLOR", "PHASE_COLORS", "up_direction"]

BEAM_COLOR = (230, 60, 20)
"""RGB of the beam's elements (the browser test looks for it)."""

ROBOT_COLOR = (110, 130, 160)
"""RGB of the robot's links."""

PHASE_COLORS = {"A": (40, 110, 220), "B": (235, 170, 0), "C": (30, 160, 80)}
"""RGB of the tip's trace in each phase."""

LINK_RADIUS = 0.012
"""Link radius per metre of the robot's size."""

MIN_THICKNESS = 0.002
"""m; a strip is drawn at least this thick (a 1 mm steel strip would vanish edge-on)."""


def up_direction(gravity: np.ndarray) -> np.ndarray:
    """(3,) unit vector against gravity (+z when there is none)."""
    g = np.asarray(gravity, dtype=float)
    return -g / np.linalg.norm(g) if np.linalg.norm(g) > 0 else np.array([0.0, 0.0, 1.0])


def _cylinder(segments: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """A closed unit cylinder along x from 0 to 1, radius 1: (vertices (V, 3), faces (F, 3))."""
    a = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    ring = np.column_stack([np.cos(a), np.sin(a)])
    vertices = np.vstack([np.column_stack([np.full(segments, x), ring]) for x in (0.0, 1.0)] + [[[0, 0, 0], [1, 0, 0]]])
    i = np.arange(segments)
    j = (i + 1) % segments
    c0, c1 = 2 * segments, 2 * segments + 1
    faces = np.vstack(
        [
            np.column_stack([i, j, j + segments]),
            np.column_stack([i, j + segments, i + segments]),
            np.column_stack([np.full(segments, c0), j, i]),
            np.column_stack([np.full(segments, c1), i + segments, j + segments]),
        ]
    )
    return vertices, faces


def _box() -> tuple[np.ndarray, np.ndarray]:
    """A unit box, x from 0 to 1, y and z from -1/2 to 1/2: (vertices (8, 3), faces (12, 3))."""
    vertices = np.array([[x, y, z] for x in (0.0, 1.0) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
    faces = np.array(
        [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4]]
        + [[1, 5, 7], [1, 7, 3]]
    )
    return vertices, faces


def _f32(a: np.ndarray) -> np.ndarray:
    """`a` as float32 (viser sends optional arrays, the scales, with their own dtype)."""
    return np.ascontiguousarray(a, dtype=np.float32)


def _segment_quaternions(start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """(L, 4) rotations taking the x axis to the directions start → end (L, 3)."""
    d = end - start
    d = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12)
    helper = np.where(np.abs(d[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[0.0, 1.0, 0.0]])
    y = np.cross(helper, d)
    y /= np.linalg.norm(y, axis=-1, keepdims=True)
    return quaternions(np.stack([d, y, np.cross(d, y)], axis=-1))


class Drawing:
    """The scene nodes of one model, updated by :meth:`show`.

    Args:
      scene: a viser ``SceneApi`` (``server.scene``).
      layout: the model's :class:`rfemb.view.Layout`.
      up: (3,) the scene's up direction (against gravity).
    """

    def __init__(self, scene, layout: Layout, up: np.ndarray):
        self.scene, self.layout = scene, layout
        size = layout.size
        self.link_radius = LINK_RADIUS * size
        cylinder, box = _cylinder(), _box()
        scene.set_up_direction(tuple(float(u) for u in up))
        plane = {0: "yz", 1: "xz", 2: "xy"}[int(np.argmax(np.abs(up)))]
        scene.add_grid(
            "/ground", width=4 * size, height=4 * size, plane=plane, cell_size=0.25 * size, section_size=size
        )
        scene.add_frame("/base", axes_length=0.2 * size, axes_radius=0.01 * size)
        count = len(layout.link_bodies)
        self.links = scene.add_batched_meshes_simple(
            "/robot/links",
            *cylinder,
            batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (count, 1)),
            batched_positions=np.zeros((count, 3)),
            batched_scales=np.ones((count, 3)),
            batched_colors=ROBOT_COLOR,
        )
        self.frames = scene.add_batched_axes(
            "/frames",
            batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (len(layout.frames), 1)),
            batched_positions=np.zeros((len(layout.frames), 3)),
            axes_length=0.05 * size,
            axes_radius=0.0025 * size,
        )
        self.elements = None
        if layout.look is not None:
            look = layout.look
            m1 = len(layout.carriers)
            width = np.array([1.0, max(look.width1, MIN_THICKNESS), max(look.width2, MIN_THICKNESS)])
            self.section = width * (0.5 if look.round else 1.0)
            self.elements = scene.add_batched_meshes_simple(
                "/beam/elements",
                *(cylinder if look.round else box),
                batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (m1, 1)),
                batched_positions=np.zeros((m1, 3)),
                batched_scales=np.ones((m1, 3)),
                batched_colors=BEAM_COLOR,
                flat_shading=not look.round,
            )
        self.trace = None
        self.caption_at = np.zeros(3)
        self.caption = scene.add_label("/caption", "", anchor="bottom-center", font_screen_scale=1.2)

    def show(self, poses: Poses, i: int, caption: str | None = None) -> None:
        """Move every part to sample `i` of `poses` and set the caption (None: keep it)."""
        start, end = poses.link_start[i], poses.link_end[i]
        if len(start):
            wxyz = _segment_quaternions(start, end)
            length = np.linalg.norm(end - start, axis=-1)
            r = self.link_radius
            self.links.batched_positions = start
            self.links.batched_wxyzs = wxyz
            self.links.batched_scales = _f32(
                np.column_stack([length, np.full_like(length, r), np.full_like(length, r)])
            )
        if len(self.layout.frames):
            self.frames.batched_positions = poses.frame_position[i]
            self.frames.batched_wxyzs = poses.frame_wxyz[i]
        if self.elements is not None:
            self.elements.batched_positions = poses.element_start[i]
            self.elements.batched_wxyzs = poses.element_wxyz[i]
            self.elements.batched_scales = _f32(
                poses.element_length[i][:, None] * [1.0, 0.0, 0.0] + self.section * [0, 1, 1]
            )
        if caption is not None:
            self.set_caption(caption)

    def set_caption(self, caption: str) -> None:
        """The caption's text (a new label node: the client keeps a label's first text)."""
        self.caption = self.scene.add_label(
            "/caption", caption, position=tuple(self.caption_at), anchor="bottom-center", font_screen_scale=1.2
        )

    def show_trace(self, poses: Poses, motion: Motion) -> None:
        """(Re)draw the tip's whole trace, coloured by phase."""
        if self.elements is None or poses.tip.shape[0] < 2:
            return
        points = np.stack([poses.tip[:-1], poses.tip[1:]], axis=1)
        colors = np.array([PHASE_COLORS[motion.phase(t)] for t in motion.t[:-1]], dtype=np.uint8)
        if self.trace is not None:
            self.trace.remove()
        self.trace = self.scene.add_line_segments(
            "/beam/trace", points, np.repeat(colors[:, None], 2, axis=1), thickness=3.0, thickness_units="screen"
        )
