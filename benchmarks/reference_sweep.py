"""Converged reference of the 200-case planar sweep (Δt_b 0.40-0.60 s, c = 1), kept as data.

Every case is integrated independently of rfemb's integrators: fixed-step classical RK4
(h = 8e-5 s, converged to ~1e-9 relative in ``reference_planar.py``) of the partitioned
equations on rfemb's compiled M/F kernel, pieces split at t_bo, t_bf and the window start,
extrema refined by parabolas (``peers.residual_range``). Writes
``benchmarks/data/reference_sweep_planar.json``.

Run: ``python benchmarks/reference_sweep.py`` (about 2 s per case).
"""

from __future__ import annotations

import json
import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from reference_planar import Problem
from rfemb.paper import planar

OUT = pathlib.Path(__file__).resolve().parent / "data" / "reference_sweep_planar.json"
BRAKING = np.linspace(0.40, 0.60, 200)
STEP = 8e-5


def main() -> None:
    """Compute every case and write the JSON file."""
    values = []
    for i, dtb in enumerate(BRAKING):
        problem = Problem(planar(float(dtb), 1.0))
        if i == 0:
            problem.warm_up()
        values.append(problem.rk4(STEP) * 1e3)
        print(f"{i + 1:3d}/{BRAKING.size}  Δt_b = {dtb:.6f} s: {values[-1]:.9f} mm", flush=True)
    data = {
        "scenario": "planar",
        "damping": 1.0,
        "method": f"RK4, h = {STEP} s, refined extrema",
        "braking_time": BRAKING.tolist(),
        "residual_tip_range_mm": values,
    }
    OUT.write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
