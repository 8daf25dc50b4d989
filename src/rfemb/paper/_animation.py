"""An animated GIF of the planar motion, the beam's deflection magnified.

matplotlib and Pillow (the ``plot`` extra) are imported only inside :func:`animate_planar`;
the GIF is written through :func:`rfemb.io.atomic_path`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rfemb.dynamics import frame_position, orientations, positions
from rfemb.io import atomic_path
from rfemb.paper._cases import Case
from rfemb.paper._plots import PHASE_COLOURS, new_figure

__all__ = ["GIF_DPI", "MAGNIFY", "animate_planar"]

GIF_DPI = 80
"""dpi of the animation frames."""

MAGNIFY = 50.0
"""Factor on the SDE angles in the animation (the beam's deflection magnified)."""

TRAIL = 25
"""Frames of the tip's trail."""


def _planar_chain(case: Case, times: np.ndarray, magnify: float) -> tuple[np.ndarray, np.ndarray]:
    """(robot points (F, 4, 2), beam points (F, m + 2, 2)) m at the (F,) `times`, SDE angles × `magnify`."""
    sc, res = case.scenario, case.result
    q, _ = res.state(times)
    q[:, res.free] *= magnify
    model = sc.model
    T, T_parent = orientations(model, q)
    _, origin, _ = positions(model, q, T, T_parent)
    tip = frame_position(model, q, sc.tip_frame)
    robot = np.concatenate([np.zeros((times.size, 1, 3)), origin[:, list(res.driven)]], axis=1)
    sdes = sc.beam.joints_of("bend1")
    beam = np.concatenate([origin[:, [res.driven[-1]]], origin[:, sdes], tip[:, None]], axis=1)
    return robot[..., :2], beam[..., :2]


def _panel(ax, case: Case, lo: np.ndarray, hi: np.ndarray) -> tuple:
    """Set up one case's axes over the box [lo, hi] (m); its (robot, beam, trail) lines, empty."""
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(f"Δt_b = {case.braking_time:.4g} s: residual {case.tip_range_mm:.3g} mm", fontsize=9)
    ax.plot([lo[0], hi[0]], [0, 0], color="0.6", lw=0.8)
    (robot,) = ax.plot([], [], "-o", color="0.25", lw=3, ms=4)
    (beam,) = ax.plot([], [], "-", color="C0", lw=2)
    (trail,) = ax.plot([], [], "-", color="C3", lw=0.6, alpha=0.6)
    ax.set_xlabel(" ", fontsize=9)  # time and phase, set per frame
    return robot, beam, trail


def _draw(panel: tuple, ax, case: Case, chain: tuple[np.ndarray, np.ndarray], k: int, t: float) -> None:
    """Frame `k` (time `t`, s) of one panel: robot, beam, the tip's trail, time and phase."""
    robot, beam, trail = panel
    rp, bp = chain
    sc = case.scenario
    phase = "A" if t < sc.t_brake else ("B" if t < sc.t_stop else "C")
    robot.set_data(rp[k, :, 0], rp[k, :, 1])
    beam.set_data(bp[k, :, 0], bp[k, :, 1])
    start = max(0, k - TRAIL)
    trail.set_data(bp[start : k + 1, -1, 0], bp[start : k + 1, -1, 1])
    ax.set_xlabel(f"t = {t:.3f} s,  phase {phase}", fontsize=9, color=PHASE_COLOURS[phase])


def animate_planar(
    path: Path, cases: tuple[Case, ...], *, frames: int = 140, fps: int = 25, magnify: float = MAGNIFY
) -> Path:
    """GIF of the planar motion, one panel per case: arms, and the beam with its SDE angles
    × `magnify`; time and phase shown. Frames equally spaced in time up to the earliest end.

    Args:
      path: the GIF file.
      cases: planar cases, one panel each.
      frames: frame count.
      fps: frames per second.
      magnify: factor on the SDE angles.
    """
    from matplotlib.animation import PillowWriter

    times = np.linspace(0.0, min(c.scenario.t_end for c in cases), frames)
    chains = [_planar_chain(c, times, magnify) for c in cases]
    every = np.concatenate([np.concatenate([r.reshape(-1, 2), b.reshape(-1, 2)]) for r, b in chains])
    lo, hi = every.min(axis=0) - 0.08, every.max(axis=0) + 0.08
    fig = new_figure(3.6 * len(cases), 3.0)
    axes = np.atleast_1d(fig.subplots(1, len(cases)))
    panels = [_panel(ax, case, lo, hi) for ax, case in zip(axes, cases)]
    fig.suptitle(f"planar, c = {cases[0].scenario.damping:g} N·m·s/rad; beam deflection ×{magnify:g}", fontsize=9)
    writer = PillowWriter(fps=fps)
    with atomic_path(path) as tmp, writer.saving(fig, str(tmp), dpi=GIF_DPI):
        for k, t in enumerate(times):
            for panel, ax, case, chain in zip(panels, axes, cases, chains):
                _draw(panel, ax, case, chain, k, t)
            writer.grab_frame()
    return Path(path)
