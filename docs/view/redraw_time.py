"""Redraw time of the viewer's live braking slider, against the bare simulation in the same run.

    python docs/view/redraw_time.py spatial      (or planar, gantry, a model file)

Twelve braking lengths from 0.7 to 1.25 times the model's, each timed, interleaved: as a slider change
(`Live.apply`: simulate, sample the 10 ms display grid, exact residual, poses, redraw; one BLAS thread),
and as the bare simulation with its samples, with BLAS's default threads and with one. Prints medians in ms.
"""

import statistics
import sys
import time

from threadpoolctl import threadpool_limits

from rfemb.io import load_scenario
from rfemb.view import serve


def _bare(scenario, braking: float) -> float:
    """s to simulate `scenario` with braking length `braking` and sample it every 10 ms."""
    start = time.perf_counter()
    result = scenario.with_braking(braking).simulate(sample_dt=0.01)
    result.q, result.driving_torques  # noqa: B018 (the samples are computed on first access)
    return time.perf_counter() - start


def main(name: str) -> None:
    scenario = load_scenario(name)
    viewer = serve(scenario)
    viewer.live.apply(0.9 * scenario.braking_time)  # compile and warm up both paths
    _bare(scenario, 0.8 * scenario.braking_time)
    change, bare, bare_one = [], [], []
    for k in range(12):
        braking = scenario.braking_time * (0.7 + 0.05 * k)
        bare.append(_bare(scenario, braking))
        with threadpool_limits(limits=1, user_api="blas"):
            bare_one.append(_bare(scenario, braking))
        change.append(viewer.live.apply(braking))
    viewer.stop()
    ms = [1e3 * statistics.median(v) for v in (change, bare, bare_one)]
    print(
        f"{name}: slider change {ms[0]:.0f} ms (min {1e3 * min(change):.0f}); simulate + samples "
        f"{ms[1]:.0f} ms (BLAS default threads), {ms[2]:.0f} ms (one thread)"
    )


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "spatial")
