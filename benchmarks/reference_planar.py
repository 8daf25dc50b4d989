"""Converged reference residual tip range of the planar scenario (c = 1), Δt_b = 0.509, 0.469 s.

Independent of rfemb's integrator: rfemb's partitioned equations

    M_ff q_f'' = -k (q_f - rest) - c q_f' - F_f - M_fd q_d''

with M and F from the compiled kernel (:func:`rfemb.dynamics._compiled.mass_matrix_and_bias_into`,
called from a Numba loop) and the braking profile re-implemented here (checked against the
scenario's drives), integrated by

* classical RK4 at fixed steps h = 8e-5, 4e-5, 2e-5 s (each smooth piece [0, t_bo],
  [t_bo, t_bf], [t_bf, t_bf + 0.05], [t_bf + 0.05, t_end] cut into equal steps, so no step
  straddles a jump of q_d'' and the window opens on a step); the error of RK4 falls as h⁴,
  so the spread of the three values bounds the error of the finest one;
* SciPy DOP853 (explicit, order 8, adaptive) at rtol 1e-11, atol 1e-13, same pieces, dense
  output sampled every 1e-5 s;

and compared with rfemb's own ``scenario.simulate(method=..., rtol=1e-10, atol=1e-12)`` (Radau
and rfemb's default "modal" integrator) measured
with :func:`rfemb.analysis.residual_vibration` (for Radau it samples every 1e-4 s: each
sampled extremum of the 12.6 Hz mode is low by up to (2π f 1e-4)²/8 ≈ 8e-6 of the
amplitude) and with the refined metric below on its dense output. The residual is the peak-to-peak of the tip's
y over (t_bf + 0.05 s, t_end), from the samples with the extrema refined by a parabola
(:func:`peers.residual_range`). Writes ``benchmarks/data/reference_planar.json``.

Run: ``python benchmarks/reference_planar.py [--quick]`` (about three minutes on an idle
two-core machine, mostly rfemb's Radau at rtol 1e-10; --quick skips rfemb's own runs).
"""

from __future__ import annotations

import json
import math
import pathlib
import sys
import time

import numpy as np
from numba import njit
from scipy.integrate import solve_ivp

from rfemb.analysis import residual_vibration
from rfemb.dynamics import frame_position
from rfemb.dynamics._compiled import kernel_model, make_workspace, mass_matrix_and_bias_into
from rfemb.integrate._simulate import PartitionedSystem
from rfemb.model import Braking
from rfemb.paper import planar

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from peers import initial_state, residual_range

CASES = (0.509, 0.469)
RK4_STEPS = (8e-5, 4e-5, 2e-5)
OUT = pathlib.Path(__file__).resolve().parent / "data" / "reference_planar.json"


@njit(cache=True)
def _drive(t, piece, w, t0, dt, s0):
    """Braking profile (q, q', q'') of one joint on the smooth piece containing `piece`."""
    if piece < t0:
        return s0 + w * t, w, 0.0
    if piece < t0 + dt:
        tau = t - t0
        return s0 + w * t0 + w * tau - 0.5 * w * tau * tau / dt, w * (1.0 - tau / dt), -w / dt
    return s0 + w * (t0 + 0.5 * dt), 0.0, 0.0


@njit(cache=True)
def _rhs(t, y, piece, arrays, free, driven, profile, k, c, rest, q, qd, M, F, bodies):
    """d/dt (q_f, q_f') of the partitioned equations; profile rows: (w, t_bo, Δt_b, start)."""
    nf = free.size
    qdd_d = np.empty(driven.size)
    for m in range(driven.size):
        j = driven[m]
        q[j], qd[j], qdd_d[m] = _drive(t, piece, profile[m, 0], profile[m, 1], profile[m, 2], profile[m, 3])
    for m in range(nf):
        q[free[m]], qd[free[m]] = y[m], y[nf + m]
    mass_matrix_and_bias_into(arrays.body, q, qd, M, F, bodies)
    Mff = np.empty((nf, nf))
    b = np.empty(nf)
    for r in range(nf):
        i = free[r]
        b[r] = -k[i] * (q[i] - rest[i]) - c[i] * qd[i] - F[i]
        for m in range(driven.size):
            b[r] -= M[i, driven[m]] * qdd_d[m]
        for s in range(nf):
            Mff[r, s] = M[i, free[s]]
    out = np.empty(2 * nf)
    out[:nf] = y[nf:]
    out[nf:] = np.linalg.solve(Mff, b)
    return out


@njit(cache=True)
def _rk4(t0, t1, steps, y0, arrays, free, driven, profile, k, c, rest, n):
    """Classical RK4 over [t0, t1] in `steps` equal steps; returns y at every step (steps+1, 2nf)."""
    q, qd, M, F = np.zeros(n), np.zeros(n), np.empty((n, n)), np.empty(n)
    bodies = make_workspace(n).bodies
    piece = 0.5 * (t0 + t1)
    h = (t1 - t0) / steps
    out = np.empty((steps + 1, y0.size))
    out[0] = y0
    y = y0.copy()
    for s in range(steps):
        t = t0 + s * h
        k1 = _rhs(t, y, piece, arrays, free, driven, profile, k, c, rest, q, qd, M, F, bodies)
        k2 = _rhs(t + 0.5 * h, y + 0.5 * h * k1, piece, arrays, free, driven, profile, k, c, rest, q, qd, M, F, bodies)
        k3 = _rhs(t + 0.5 * h, y + 0.5 * h * k2, piece, arrays, free, driven, profile, k, c, rest, q, qd, M, F, bodies)
        k4 = _rhs(t + h, y + h * k3, piece, arrays, free, driven, profile, k, c, rest, q, qd, M, F, bodies)
        y = y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        out[s + 1] = y
    return out


class Problem:
    """The planar scenario's partitioned system in the arrays the Numba loop takes."""

    def __init__(self, scenario):
        system = PartitionedSystem(scenario.model, scenario.drives)
        for d in system.drives:
            if not isinstance(d, Braking):
                raise TypeError(f"only Braking drives are re-implemented here, got {d!r}")
        self.scenario, self.system, model = scenario, system, scenario.model
        self.arrays = kernel_model(model).arrays()
        self.free, self.driven = system.free.astype(np.int64), system.driven.astype(np.int64)
        self.profile = np.array([[d.speed, d.t_brake, d.duration, d.start] for d in system.drives])
        self.k, self.c, self.rest = (np.array(a, float) for a in (model.stiffness, model.damping, model.rest))
        q0, _ = initial_state(scenario)
        self.y0 = np.concatenate([q0[self.free], np.zeros(self.free.size)])
        lo, hi = scenario.window
        self.cuts = (0.0, scenario.t_brake, scenario.t_stop, lo, hi)
        self._check_drives()

    def _check_drives(self):
        """The re-implemented profile equals the scenario's drives (to round-off)."""
        for t in np.linspace(0.0, self.scenario.t_end, 977):
            ref = self.system.driven_motion(t)
            for m, p in enumerate(self.profile):
                assert np.allclose(_drive(t, t, *p), ref[:, m], rtol=0, atol=1e-13), (t, m)

    def rhs(self, t, y, piece):
        """d/dt y for SciPy (fresh work arrays)."""
        n = self.scenario.model.n
        return _rhs(
            t,
            y,
            piece,
            self.arrays,
            self.free,
            self.driven,
            self.profile,
            self.k,
            self.c,
            self.rest,
            np.zeros(n),
            np.zeros(n),
            np.empty((n, n)),
            np.empty(n),
            make_workspace(n).bodies,
        )

    def tip_y(self, y: np.ndarray) -> np.ndarray:
        """Tip y (m) for free states y (N, 2nf) in phase C (driven joints at their final pose)."""
        q = np.empty((y.shape[0], self.scenario.model.n))
        q[:, self.free] = y[:, : self.free.size]
        q[:, self.driven] = self.system.driven_motion(self.scenario.t_end)[0]
        return frame_position(self.scenario.model, q, self.scenario.tip_frame)[:, self.scenario.vertical]

    def warm_up(self) -> None:
        """Compile the Numba loop (one tiny step; not timed)."""
        _rk4(
            0.0,
            1e-6,
            1,
            self.y0,
            self.arrays,
            self.free,
            self.driven,
            self.profile,
            self.k,
            self.c,
            self.rest,
            self.scenario.model.n,
        )
        self.rhs(0.0, self.y0, 0.1)

    def rk4(self, h: float) -> float:
        """Residual tip range (m) by fixed-step RK4 with steps of about h (s)."""
        y = self.y0
        n = self.scenario.model.n
        for a, b in zip(self.cuts[:-1], self.cuts[1:]):
            steps = max(1, math.ceil((b - a) / h - 1e-9))
            traj = _rk4(a, b, steps, y, self.arrays, self.free, self.driven, self.profile, self.k, self.c, self.rest, n)
            y = traj[-1]
        t = np.linspace(self.cuts[-2], self.cuts[-1], traj.shape[0])
        return residual_range(t, self.tip_y(traj), self.scenario.window)

    def dop853(self, rtol=1e-11, atol=1e-13, sample=1e-5) -> float:
        """Residual tip range (m) by SciPy DOP853 (adaptive), dense output every `sample` s."""
        y = self.y0
        for a, b in zip(self.cuts[:-1], self.cuts[1:]):
            sol = solve_ivp(
                self.rhs, (a, b), y, method="DOP853", rtol=rtol, atol=atol, dense_output=True, args=(0.5 * (a + b),)
            )
            y = sol.y[:, -1]
        t = np.linspace(self.cuts[-2], self.cuts[-1], math.ceil((self.cuts[-1] - self.cuts[-2]) / sample) + 1)
        return residual_range(t, self.tip_y(sol.sol(t).T), self.scenario.window)


def _timed(fn, *args):
    """(fn(*args), wall time in s)."""
    start = time.perf_counter()
    value = fn(*args)
    return value, time.perf_counter() - start


def _rfemb_estimate(scenario, method: str) -> dict:
    """rfemb's own simulation (`method`, rtol 1e-10, atol 1e-12) measured by rfemb.analysis._metrics and
    by the refined metric on its dense output (1e-5 s samples)."""
    result, wall = _timed(lambda: scenario.simulate(method=method, rtol=1e-10, atol=1e-12))
    rv = residual_vibration(result, scenario.window, frame=scenario.tip_frame, vertical=scenario.vertical)
    t = np.arange(scenario.window[0], scenario.window[1], 1e-5)
    refined = residual_range(t, result.frame_positions(scenario.tip_frame, t)[:, scenario.vertical], scenario.window)
    print(
        f"  rfemb {method} rtol=1e-10: {rv.tip_range * 1e3:.9f} mm (rfemb.analysis._metrics), "
        f"{refined * 1e3:.9f} mm (1e-5 s samples, refined extrema) ({wall:.1f} s)",
        flush=True,
    )
    return {
        "method": method,
        "rtol": 1e-10,
        "atol": 1e-12,
        "tip_range_mm": rv.tip_range * 1e3,
        "tip_range_refined_mm": refined * 1e3,
        "wall_time_s": wall,
    }


def reference_case(braking_time: float, *, with_rfemb: bool = True) -> dict:
    """All estimates (mm) of the residual tip range for one Δt_b, with wall times (s)."""
    scenario = planar(braking_time, 1.0)
    problem = Problem(scenario)
    problem.warm_up()
    row = {
        "braking_time": braking_time,
        "damping": 1.0,
        "t_brake": scenario.t_brake,
        "t_stop": scenario.t_stop,
        "t_end": scenario.t_end,
        "window": list(scenario.window),
        "rk4": [],
    }
    for h in RK4_STEPS:
        value, wall = _timed(problem.rk4, h)
        row["rk4"].append({"h": h, "tip_range_mm": value * 1e3, "wall_time_s": wall})
        print(f"  RK4 h={h:.0e}: {value * 1e3:.9f} mm ({wall:.1f} s)", flush=True)
    value, wall = _timed(problem.dop853)
    row["dop853"] = {"rtol": 1e-11, "atol": 1e-13, "tip_range_mm": value * 1e3, "wall_time_s": wall}
    print(f"  DOP853 rtol=1e-11: {value * 1e3:.9f} mm ({wall:.1f} s)", flush=True)
    if with_rfemb:
        for method in ("Radau", "modal"):
            row[f"rfemb_{method.lower()}"] = _rfemb_estimate(scenario, method)
    values = [r["tip_range_mm"] for r in row["rk4"]]
    row["reference_mm"] = values[-1]
    row["rk4_spread_mm"] = max(values) - min(values)
    row["dop853_minus_reference_mm"] = row["dop853"]["tip_range_mm"] - values[-1]
    return row


def main() -> None:
    """Compute both cases, print them and write the JSON file."""
    quick = "--quick" in sys.argv[1:]  # skip rfemb's own (slow) Radau and modal runs
    rows = []
    for dtb in CASES:
        print(f"planar, c = 1, Δt_b = {dtb} s", flush=True)
        rows.append(reference_case(dtb, with_rfemb=not quick))
    data = {
        "scenario": "planar",
        "method": __doc__.split("\n\n")[0],
        "reference": "RK4 at the finest step",
        "cases": rows,
    }
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(json.dumps(data, indent=1) + "\n")
    for r in rows:
        print(
            f"Δt_b = {r['braking_time']}: reference {r['reference_mm']:.6f} mm "
            f"(RK4 spread {r['rk4_spread_mm']:.1e} mm, DOP853 - ref {r['dop853_minus_reference_mm']:.1e} mm)"
        )
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
