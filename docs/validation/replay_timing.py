"""CPU time of `rfemb.validation.replay` on panda-strip logs, default (modal tail) and linear tail, side by side.

    python docs/validation/replay_timing.py LOGS_DIR [NAME...]

Each replay is timed three times (process CPU time, the log read beforehand); the best of three is printed.
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

from rfemb.io import load_scenario, read_robot_log
from rfemb.validation import replay


def main() -> None:
    folder = Path(sys.argv[1])
    names = sys.argv[2:] or ["ocp_Xup_15cm_0.35s_1", "ocp_Z_35cm_0.61s_1", "ocp_Xdown_25cm_0.44s_1", "impulse_Z_1"]
    warnings.simplefilter("ignore", RuntimeWarning)
    scenario = load_scenario("panda-strip")
    for name in names:
        log = read_robot_log(folder / f"{name}.csv.xz")
        replay(scenario, log)  # compile and warm up
        best = {}
        for _ in range(3):
            for tail in ("modal", "linear"):
                start = time.process_time()
                replay(scenario, log, tail=tail)
                best[tail] = min(best.get(tail, 1e9), time.process_time() - start)
        print(f"{name}: {log.t[-1]:.1f} s log, CPU {best['modal']:.3f} s default, {best['linear']:.3f} s linear tail")


if __name__ == "__main__":
    main()
