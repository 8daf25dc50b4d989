"""Largest MuJoCo / Exudyn steps that reproduce the planar reference residual within 1 %.

Reads ``benchmarks/data/reference_planar.json`` (run ``reference_planar.py`` first), checks
both peer models against rfemb (mass matrix, bias, frames), searches the largest step of
each peer whose residual tip range is within 1 % of the reference for Δt_b = 0.509 and
0.469 s (c = 1), times that step (best of five runs: the machine may be shared) and writes
``benchmarks/data/peers_planar.json``.

Run: ``python benchmarks/run_peers.py`` (a few minutes).
"""

from __future__ import annotations

import json
import math
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import peers
from rfemb.paper import planar, spatial

DATA = pathlib.Path(__file__).resolve().parent / "data"
MUJOCO_STEPS = (5e-4, 3e-4, 2e-4, 1.8e-4, 1.5e-4, 1.25e-4, 1e-4, 5e-5)
EXUDYN_STEPS = (2e-3, 1.5e-3, 1.25e-3, 1e-3, 8e-4, 7e-4, 6e-4, 5.5e-4, 5e-4, 4e-4, 2.5e-4)
REPEATS = 5


def _best_time(fn, step: float) -> tuple[float, float]:
    """Shortest wall time and shortest CPU time of REPEATS runs at `step`."""
    runs = [fn(step) for _ in range(REPEATS)]
    return min(r["wall_time"] for r in runs), min(r["cpu_time"] for r in runs)


def _search(name: str, fn, reference: float, steps) -> dict:
    """largest_step_within plus a best-of-REPEATS timing of the step found."""
    found = peers.largest_step_within(fn, reference, 0.01, steps)
    for run in found["tried"]:
        print(
            f"  {name} step {run['step']:.3g} s: {run['tip_range'] * 1e3:.6f} mm "
            f"({run['rel_error'] * 100:+.3f} %), {run['wall_time']:.3f} s"
        )
    if found["step"] is not None:
        found["wall_time_best"], found["cpu_time_best"] = _best_time(fn, found["step"])
        print(
            f"  {name}: largest step within 1 %: {found['step']:.3g} s, {found['rel_error'] * 100:+.3f} %, "
            f"best wall time {found['wall_time_best']:.3f} s, best CPU time {found['cpu_time_best']:.3f} s"
        )
    return found


def _clean(obj):
    """JSON-safe copy (NaN -> None)."""
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_clean(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def main() -> None:
    """Checks, step searches and timings; writes ``data/peers_planar.json``."""
    reference = json.loads((DATA / "reference_planar.json").read_text())
    out = {"checks": {}, "cases": []}
    for label, scenario in (("planar", planar()), ("spatial", spatial())):
        out["checks"][label] = {
            "mujoco": peers.check_mujoco(scenario.model),
            "exudyn": peers.check_exudyn(scenario.model, count=5),
        }
        print(label, json.dumps(out["checks"][label]))
    for case in reference["cases"]:
        scenario = planar(case["braking_time"], case["damping"])
        ref = case["reference_mm"] * 1e-3
        print(f"planar, Δt_b = {case['braking_time']} s: reference {ref * 1e3:.6f} mm")
        row = {"braking_time": case["braking_time"], "reference_mm": case["reference_mm"]}
        row["mujoco"] = _search("MuJoCo", lambda dt: peers.simulate_mujoco(scenario, dt), ref, MUJOCO_STEPS)
        row["exudyn"] = _search("Exudyn", lambda h: peers.simulate_exudyn(scenario, h), ref, EXUDYN_STEPS)
        out["cases"].append(row)
    out["settings"] = {
        "mujoco": "implicitfast, kp = 1e9, kv = 1e6, reference at the step's start",
        "exudyn": "ObjectKinematicTree, generalized-alpha rho_inf = 0.8, driven joints by "
        "CoordinateConstraint (index 3), Newton rtol 1e-10, EXUdense",
        "tolerance": 0.01,
        "timing": f"best of {REPEATS} runs (wall and process CPU time)",
    }
    (DATA / "peers_planar.json").write_text(json.dumps(_clean(out), indent=1) + "\n")
    print(f"wrote {DATA / 'peers_planar.json'}")


if __name__ == "__main__":
    main()
