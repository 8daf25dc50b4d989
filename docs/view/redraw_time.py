"""Redraw time of the viewer's live braking slider, against the bare simulation in the same run.

    python docs/view/redraw_time.py spatial      (or planar, gantry, a model file)

Twelve braking lengths from 0.7 to 1.25 times the model's, each timed as a slider change
(simulate, sample the 10 ms display grid, exact residual, poses, redraw; `Live.apply`) and, interleaved,
as the bare simulation with and without its samples. Prints the medians in ms.
"""

import statistics
import sys
import time

from rfemb.io import load_scenario
from rfemb.view import serve


def main(name: str) -> None:
    scenario = load_scenario(name)
    viewer = serve(scenario)
    viewer.live.apply(0.9 * scenario.braking_time)  # compile and warm up both paths
    scenario.with_braking(0.8 * scenario.braking_time).simulate()
    change, simulate, sampled = [], [], []
    for k in range(12):
        braking = scenario.braking_time * (0.7 + 0.05 * k)
        start = time.perf_counter()
        result = scenario.with_braking(braking).simulate(sample_dt=0.01)
        simulate.append(time.perf_counter() - start)
        result.q, result.driving_torques  # noqa: B018 (the samples are computed on first access)
        sampled.append(time.perf_counter() - start)
        change.append(viewer.live.apply(braking))
    viewer.stop()
    ms = {key: 1e3 * statistics.median(v) for key, v in (("change", change), ("sim", simulate), ("sampled", sampled))}
    print(
        f"{name}: slider change {ms['change']:.0f} ms (min {1e3 * min(change):.0f}); "
        f"simulate alone {ms['sim']:.0f} ms; simulate + samples {ms['sampled']:.0f} ms"
    )


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "spatial")
