"""Live parameters: the braking length, damping and stiffness sliders, re-simulating on every change.

The braking length changes the drives only (:meth:`rfemb.analysis.Scenario.with_braking`, no
model rebuild: the fast path). Damping and stiffness scale the model file's beam tables
(``beams[i].damping`` and ``beams[i].stiffness_scale``) and reload the model, once per pair of
values. Each change runs with one BLAS thread: for matrices of this size (tens of modes) the threads of a
multithreaded BLAS cost more than they give, most of all on a loaded machine (docs/view.md measures it).
Changes arriving during a simulation are merged: the newest values run next. Every rescaled model is
kept, so returning to earlier values needs no reload.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from rfemb._errors import ModelError, SimulationError
from rfemb.analysis import Scenario
from rfemb.io import load_scenario
from rfemb.view._motion import Motion, simulate_motion

__all__ = ["Live", "rescaled", "scalable"]


def scalable(scenario: Scenario) -> bool:
    """True when the scenario comes from a model file whose beams can be rescaled."""
    document = scenario.parameters.get("model") if isinstance(scenario.parameters, dict) else None
    return scenario.source != "python" and isinstance(document, dict) and bool(document.get("beams"))


def rescaled(scenario: Scenario, damping_scale: float = 1.0, stiffness_scale: float = 1.0) -> Scenario:
    """`scenario` with every beam's damping and stiffness scaled.

    Scaling needs a model-file scenario (:func:`scalable`); the model is reloaded with the
    overrides ``beams[i].damping`` ({its kind: value × damping_scale}) and
    ``beams[i].stiffness_scale`` (its value × stiffness_scale) added to the scenario's own.
    """
    if (damping_scale, stiffness_scale) == (1.0, 1.0):
        return scenario
    if not scalable(scenario):
        raise ModelError(f"scenario {scenario.name!r} is not from a model file; only its braking length can change")
    overrides = dict(scenario.parameters.get("overrides", {}))
    for i, beam in enumerate(scenario.parameters["model"]["beams"]):
        damping = beam.get("damping", {})
        overrides[f"beams[{i}].damping"] = {
            kind: value * damping_scale if isinstance(value, (int, float)) else value for kind, value in damping.items()
        }
        overrides[f"beams[{i}].stiffness_scale"] = float(beam.get("stiffness_scale", 1.0)) * stiffness_scale
    return load_scenario(scenario.source, overrides)


class Live:
    """The parameter sliders of a viewer and the worker that re-simulates.

    Args:
      scenario: the scenario (with braking drives).
      gui: the viser GUI to add the sliders to.
      show: called with every new :class:`rfemb.view.Motion`.

    Attributes:
      times: s, duration of every change (simulation, poses and redraw).
    """

    def __init__(self, scenario: Scenario, gui, show: Callable[[Motion], None]):
        self.scenario, self.show = scenario, show
        self.times: list[float] = []
        self._pending: tuple | None = None
        self._models = {(1.0, 1.0): scenario}
        self._wake = threading.Condition()
        self._closed = False
        t_eq = scenario.equivalent_time
        with gui.add_folder("Parameters (re-simulated)"):
            self.braking = gui.add_slider(
                "braking Δt_b (s)",
                min=round(0.05 * t_eq, 3),
                max=round(2.0 * t_eq, 3),
                step=0.001,
                initial_value=float(scenario.braking_time),
            )
            scale = scalable(scenario)
            self.damping = gui.add_slider(
                "damping ×", min=0.1, max=5.0, step=0.1, initial_value=1.0, disabled=not scale
            )
            self.stiffness = gui.add_slider(
                "stiffness ×", min=0.5, max=2.0, step=0.01, initial_value=1.0, disabled=not scale
            )
            self.status = gui.add_markdown("")
        for slider in (self.braking, self.damping, self.stiffness):
            slider.on_update(lambda _: self.request())
        self._worker = threading.Thread(target=self._run, daemon=True)
        self._worker.start()

    def describe(self, motion: Motion, seconds: float | None) -> None:
        """Show the residual of `motion` and the time its change took."""
        residual = "—" if motion.residual is None else f"{motion.residual * 1e3:.4g} mm"
        took = "" if seconds is None else f" · re-simulated and redrawn in {seconds * 1e3:.0f} ms"
        self.status.content = f"**residual vibration** (tip, peak-to-peak after the stop): **{residual}**{took}"

    def request(self) -> None:
        """Queue a re-simulation with the sliders' values."""
        with self._wake:
            self._pending = (self.braking.value, self.damping.value, self.stiffness.value, time.perf_counter())
            self._wake.notify()

    def apply(self, braking: float, damping_scale: float = 1.0, stiffness_scale: float = 1.0) -> float:
        """Re-simulate with these values and show the motion now; returns the seconds it took."""
        start = time.perf_counter()
        self._change(braking, damping_scale, stiffness_scale, start)
        return self.times[-1]

    def _change(self, braking, damping_scale, stiffness_scale, start) -> None:
        from threadpoolctl import threadpool_limits  # the view extra's, like viser

        with threadpool_limits(limits=1, user_api="blas"):  # BLAS threads cost more than they give on these sizes
            self._resimulate(braking, damping_scale, stiffness_scale, start)

    def _resimulate(self, braking, damping_scale, stiffness_scale, start) -> None:
        try:
            key = (damping_scale, stiffness_scale)
            if key not in self._models:
                self._models[key] = rescaled(self.scenario, *key)
            motion = simulate_motion(self._models[key].with_braking(braking))
        except (ModelError, SimulationError) as err:
            self.status.content = f"**cannot simulate these values**: {err}"
            return
        self.show(motion)
        self.times.append(time.perf_counter() - start)
        self.describe(motion, self.times[-1])

    def _run(self) -> None:
        while True:
            with self._wake:
                while self._pending is None and not self._closed:
                    self._wake.wait()
                if self._closed:
                    return
                values, self._pending = self._pending, None
            self._change(*values)

    def close(self) -> None:
        """Stop the worker."""
        with self._wake:
            self._closed = True
            self._wake.notify()
