"""The live viewer: a viser server showing one scenario's motion, with time, display and parameter controls.

The page holds the 3D scene (:class:`rfemb.view._scene.Drawing`) and a panel: what is shown,
the time slider with play/pause and speed, the phase, the deflection magnification, the
braking parameters (re-simulated on every change, :mod:`rfemb.view._live`) and two plots
synchronised with the time cursor (tip deflection; driving torques).
"""

from __future__ import annotations

import contextlib
import io
import socket
import threading
import time
import webbrowser

import numpy as np

from rfemb._errors import ModelError
from rfemb.analysis import Scenario
from rfemb.view._layout import layout_of
from rfemb.view._live import Live
from rfemb.view._motion import DISPLAY_DT, Motion, motion_of, simulate_motion
from rfemb.view._poses import Poses, poses
from rfemb.view._scene import PHASE_COLORS, Drawing, up_direction

__all__ = ["Viewer", "serve", "free_port", "import_viser", "caption", "place_camera", "DEFAULT_MAGNIFICATION"]

DEFAULT_MAGNIFICATION = 10.0
"""The deflection magnification the page opens with."""

SPEEDS = ("0.1", "0.25", "0.5", "1", "2")
"""Playback speeds offered (× real time)."""

FPS = 30.0
"""Frames per second of playback."""

PHASE_TEXT = {"A": "moving at speed", "B": "stopping", "C": "stopped, the beam rings out"}
"""What the robot does in each phase of a braking test."""

MOTION_PHASE_TEXT = {"A": "before the motion", "B": "moving", "C": "stopped, the beam rings out"}
"""The same for other drives (a replayed log, piecewise motions): B from the first to the last breakpoint."""


def phase_text(motion: Motion, phase: str) -> str:
    """What the robot does in `phase` of `motion`."""
    return (PHASE_TEXT if motion.braking_time is not None else MOTION_PHASE_TEXT)[phase]


def import_viser():
    """The viser module; ModelError naming the extra when it is not installed."""
    try:
        import viser
    except ImportError:
        raise ModelError("the viewer needs viser: pip install 'rfemb[view]'") from None
    return viser


def free_port() -> int:
    """A TCP port free on the loopback interface now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def caption(name: str, motion: Motion, i: int, magnification: float) -> str:
    """The scene's caption at sample i: time, phase, tip deflection, magnification."""
    t = motion.t[i]
    phase = motion.phase(t)
    return (
        f"{name} · t = {t:.2f} s · phase {phase}: {phase_text(motion, phase)} · "
        f"tip {motion.tip_deflection[i] * 1e3:+.1f} mm · bending drawn ×{magnification:g}"
    )


def place_camera(camera, drawing: Drawing, shown: Poses, up: np.ndarray) -> None:
    """Point a viser camera config (``server.initial_camera``) from the side at the box that holds
    every link and element over the whole motion `shown`; put the drawing's caption above it."""
    points = np.concatenate([shown.link_start, shown.link_end, shown.element_start, shown.tip[:, None]], axis=1)
    points = points.reshape(-1, 3)
    lo, hi = points.min(axis=0), points.max(axis=0)
    center, radius = 0.5 * (lo + hi), max(0.5 * float(np.linalg.norm(hi - lo)), 0.1)
    k = int(np.argmax(np.abs(up)))
    side = {2: np.array([1.0, -1.3, 0.8]), 1: np.array([0.35, 0.3, 1.0]), 0: np.array([0.8, 1.0, -1.3])}[k]
    camera.look_at = tuple(center)
    camera.position = tuple(center + 1.7 * radius * side / np.linalg.norm(side))
    drawing.caption_at = center + 0.8 * radius * up


class Viewer:
    """A running viewer of one scenario; :func:`serve` starts it.

    Args:
      scenario: what is shown.
      motion: its :class:`rfemb.view.Motion`.
      port: TCP port (loopback only).
      live: offer the braking-length, damping and stiffness sliders (re-simulating on change)
        when the scenario has braking drives.
      magnification: the deflection magnification to start with.

    Attributes:
      url: the page's address.  redraw_times: s, the durations of the parameter changes
        (re-simulation and redraw) so far.
    """

    def __init__(
        self, scenario: Scenario, motion: Motion, *, port: int, live: bool = True, magnification=DEFAULT_MAGNIFICATION
    ):
        viser = import_viser()
        with contextlib.redirect_stdout(io.StringIO()):
            self.server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
        self.url = f"http://127.0.0.1:{self.server.get_port()}"
        self.scenario, self.layout = scenario, layout_of(scenario)
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self.redraw_times: list[float] = []
        self.drawing = Drawing(self.server.scene, self.layout, up_direction(scenario.model.gravity))
        self._panel(magnification)
        self.live = Live(scenario, self.server.gui, self.use_motion) if live and scenario.braking_time else None
        self._plots(motion)
        self.use_motion(motion)
        place_camera(self.server.initial_camera, self.drawing, self.poses, up_direction(scenario.model.gravity))
        if self.live is not None:
            self.live.describe(motion, None)
        self._player = threading.Thread(target=self._play, daemon=True)
        self._player.start()

    def _panel(self, magnification: float) -> None:
        gui = self.server.gui
        gui.add_markdown(
            f"**{self.scenario.name}**: the robot (grey links between its joint origins) carries an elastic "
            "beam (red: its rigid finite elements, the real cross-section). The tip's trace is coloured by "
            "phase (**A** blue, **B** amber, **C** green: what each is, under Time). Drag to turn the "
            "scene, scroll to zoom."
        )
        with gui.add_folder("Time"):
            self.time = gui.add_slider("t (s)", min=0.0, max=1.0, step=DISPLAY_DT, initial_value=0.0)
            self.play = gui.add_button("Play / pause")
            self.speed = gui.add_dropdown("speed (×)", SPEEDS, initial_value="0.25")
            self.phase = gui.add_markdown("")
        with gui.add_folder("Display"):
            self.magnification = gui.add_slider(
                "bending ×", min=1.0, max=100.0, step=1.0, initial_value=float(magnification)
            )
        self.playing = False
        self.time.on_update(lambda _: self.draw())
        self.magnification.on_update(lambda _: self.use_motion(self.motion))
        self.play.on_click(lambda _: setattr(self, "playing", not self.playing))

    def _plots(self, motion: Motion) -> None:
        gui = self.server.gui
        with gui.add_folder("Plots"):
            deflection = (motion.t, motion.tip_deflection * 1e3, motion.tip_deflection * 1e3)
            self.deflection_plot = gui.add_uplot(
                deflection,
                ({"label": "t (s)"}, {"label": "tip (mm)", "stroke": "#bbb"}, {"label": "so far", "stroke": "#e63c14"}),
                title="tip deflection, mm (vertical, from the rigid beam)",
                scales={"x": {"time": False}},
                aspect=1.6,
            )
            torques = (motion.t, *motion.torques.T)
            colors = ("#2a6edc", "#eba900", "#1ea050", "#8a3ccf", "#555")
            series = [{"label": "t (s)"}] + [
                {"label": name, "stroke": colors[k % len(colors)]} for k, name in enumerate(motion.torque_names)
            ]
            self.torque_plot = gui.add_uplot(
                torques, tuple(series), title="driving torques, N·m (N)", scales={"x": {"time": False}}, aspect=1.6
            )

    def use_motion(self, motion: Motion) -> None:
        """Show `motion` (a new simulation or magnification): recompute the poses, redraw."""
        with self._lock:
            self.motion = motion
            self.poses = poses(self.scenario.model, self.layout, motion.q, self.magnification.value)
            self.drawing.show_trace(self.poses, motion)
            self.time.max = float(motion.t[-1])
            self.torque_plot.data = (motion.t, *motion.torques.T)
            self.draw()

    def draw(self) -> None:
        """Redraw the scene and the plots' cursor at the time slider's value."""
        with self._lock:
            motion = self.motion
            i = motion.index(self.time.value)
            self.drawing.show(self.poses, i, caption(self.scenario.name, motion, i, self.magnification.value))
            phase = motion.phase(motion.t[i])
            color = "#{:02x}{:02x}{:02x}".format(*PHASE_COLORS[phase])
            self.phase.content = (
                f"<span style='color:{color}'>■</span> phase **{phase}**: {phase_text(motion, phase)} "
                f"(B from t_bo = {motion.t_brake:.3g} s to t_bf = {motion.t_stop:.3g} s)"
            )
            so_far = motion.tip_deflection * 1e3
            so_far = np.where(np.arange(so_far.size) <= i, so_far, np.nan)
            self.deflection_plot.data = (motion.t, motion.tip_deflection * 1e3, so_far)

    def seek(self, t: float) -> None:
        """Move the time slider to t, s (the scene follows)."""
        self.time.value = float(np.clip(t, 0.0, self.time.max))

    def _play(self) -> None:
        last = time.perf_counter()
        while not self._stop.wait(1.0 / FPS):
            now = time.perf_counter()
            if self.playing:
                t = self.time.value + float(self.speed.value) * (now - last)
                self.seek(t if t <= self.time.max else 0.0)
            last = now

    def wait(self) -> None:
        """Block until interrupted (Ctrl-C), then stop."""
        try:
            while not self._stop.wait(0.5):
                pass
        except KeyboardInterrupt:
            pass
        self.stop()

    def stop(self) -> None:
        """Stop playback and the server."""
        self._stop.set()
        if self.live is not None:
            self.live.close()
        with contextlib.redirect_stdout(io.StringIO()):
            self.server.stop()


def serve(
    scenario: Scenario,
    result=None,
    *,
    port: int | None = None,
    open_browser: bool = False,
    live: bool = True,
    magnification: float = DEFAULT_MAGNIFICATION,
) -> Viewer:
    """Start a viewer of `scenario` on the loopback interface and return it (running in threads).

    Args:
      scenario: the scenario shown.
      result: its :class:`rfemb.integrate.SimulationResult` or :class:`rfemb.io.StoredResult`
        (None: simulate it now).
      port: TCP port, None for a free one.
      open_browser: open the page in the default browser.
      live: offer the braking-parameter sliders (for braking drives; not for a stored result).
      magnification: the deflection magnification to start with (1-100).
    """
    motion = simulate_motion(scenario) if result is None else motion_of(scenario, result)
    viewer = Viewer(
        scenario,
        motion,
        port=free_port() if port is None else port,
        live=live and result is None,
        magnification=magnification,
    )
    if open_browser:
        webbrowser.open(viewer.url)
    return viewer
