"""`--export DIR`: a self-contained recording of a motion, one HTML file that opens offline.

viser records the scene's messages (:meth:`viser.ViserServer.get_scene_serializer`) with the
time between frames and writes them, with its bundled browser client, into one HTML file
(``StateSerializer.as_html``): double-click ``index.html``, no Python and no network needed.
The recording plays with the client's own play/pause, time bar and speed; the panel (sliders,
plots) is not part of it. Its caption says what is shown once (a label re-drawn every frame lags
behind the scene in the client's playback); the trace's colours mark the phases.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import numpy as np

from rfemb.analysis import Scenario
from rfemb.io import atomic_write
from rfemb.view._layout import layout_of
from rfemb.view._motion import Motion
from rfemb.view._poses import poses
from rfemb.view._scene import Drawing, up_direction
from rfemb.view._viewer import DEFAULT_MAGNIFICATION, free_port, import_viser, place_camera

__all__ = ["export_recording", "RECORDING_FPS"]

RECORDING_FPS = 30.0
"""Frames per second of motion time in a recording."""


def export_recording(
    scenario: Scenario, motion: Motion, directory, *, magnification: float = DEFAULT_MAGNIFICATION
) -> Path:
    """Write the recording of `motion` to ``directory/index.html`` (created; written atomically).

    Args:
      scenario: the scenario shown.
      motion: its :class:`rfemb.view.Motion`.
      directory: the output directory (created if missing).
      magnification: the deflection magnification drawn.

    Returns:
      the path of the HTML file.
    """
    viser = import_viser()
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        layout = layout_of(scenario)
        drawing = Drawing(server.scene, layout, up_direction(scenario.model.gravity))
        frames = np.unique([motion.index(t) for t in np.arange(motion.t[0], motion.t[-1], 1.0 / RECORDING_FPS)])
        shown = poses(scenario.model, layout, motion.q[frames], magnification)
        everything = poses(scenario.model, layout, motion.q, magnification)
        drawing.show_trace(everything, motion)
        place_camera(server.initial_camera, drawing, everything, up_direction(scenario.model.gravity))
        drawing.set_caption(_caption(scenario.name, motion, magnification))
        serializer = server.get_scene_serializer()
        for k in range(frames.size):
            drawing.show(shown, k)
            serializer.insert_sleep(1.0 / RECORDING_FPS)
        html = serializer.as_html()
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()
    path = out / "index.html"
    with atomic_write(path, "w") as fh:
        fh.write(html)
    return path


def _caption(name: str, motion: Motion, magnification: float) -> str:
    """The recording's caption: what is shown, the phases' colours, the residual."""
    stop = "stopping" if motion.braking_time is not None else "moving"
    residual = "" if motion.residual is None else f" · residual {motion.residual * 1e3:.3g} mm"
    return (
        f"{name} · bending drawn ×{magnification:g} · tip trace: A blue, B amber ({stop} "
        f"{motion.t_brake:.3g}-{motion.t_stop:.3g} s), C green{residual}"
    )
