"""A whole MuJoCo process doing the planar case: ``python benchmarks/mujoco_process.py DIR``.

What ``rfemb simulate planar --json`` does, done by MuJoCo alone, for timing whole processes side by side
(``run.py`` section (f)): import MuJoCo and NumPy, build the model from ``DIR/planar.xml``, set the initial
state, step the case with the PD references of ``DIR/planar.npz`` (its 1 %-accurate step, ``data/peers_planar.json``)
and print the residual tip range (mm) over the window as one JSON object. :func:`prepare` writes both files from
rfemb's model (``peers.to_mujoco``'s MJCF, ``peers.simulate_mujoco``'s initial state and references); this script
itself imports neither rfemb nor Numba.
"""

from __future__ import annotations

import json
import math
import pathlib
import sys


def prepare(directory: pathlib.Path, scenario, dt: float, *, kp: float = 1e9, kv: float = 1e6) -> None:
    """Write ``planar.xml`` and ``planar.npz`` (initial state, references, window) for `scenario` at step `dt` (s)."""
    import numpy as np

    import peers
    from rfemb.dynamics import PartitionedSystem
    from rfemb.io import to_mjcf

    driven = PartitionedSystem(scenario.model, scenario.drives).driven
    xml = to_mjcf(scenario.model, driven=driven, kp=kp, kv=kv, timestep=dt, integrator="implicitfast")
    (directory / "planar.xml").write_text(xml)
    mj, order = peers.to_mujoco(scenario.model, driven, kp=kp, kv=kv, timestep=dt)
    q0, qd0 = peers.initial_state(scenario)
    steps = math.ceil(scenario.t_end / dt - 1e-9) + 1
    times = np.arange(steps) * dt
    ctrl = np.einsum("s,msk->mk", np.array([kp, kv]), peers._drive_table(scenario, times))
    np.savez(
        directory / "planar.npz",
        qpos=q0[order],
        qvel=qd0[order],
        ctrl=ctrl,
        dt=dt,
        window=np.array(scenario.window),
        vertical=scenario.vertical,
        site=scenario.tip_frame,
    )


def main(directory: pathlib.Path) -> None:
    import mujoco
    import numpy as np

    case = np.load(directory / "planar.npz")
    mj = mujoco.MjModel.from_xml_path(str(directory / "planar.xml"))
    d = mujoco.MjData(mj)
    d.qpos[:], d.qvel[:] = case["qpos"], case["qvel"]
    site, vertical, ctrl = mj.site(str(case["site"])).id, int(case["vertical"]), case["ctrl"]
    tip = np.empty(ctrl.shape[0])
    for m in range(ctrl.shape[0]):
        d.ctrl[:] = ctrl[m]
        mujoco.mj_step(mj, d)
        tip[m] = d.site_xpos[site, vertical]
    t = np.arange(ctrl.shape[0]) * float(case["dt"])
    lo, hi = case["window"]
    inside = (t >= lo) & (t <= hi)
    print(json.dumps({"residual_tip_range_mm": float(np.ptp(tip[inside])) * 1e3, "steps": int(ctrl.shape[0])}))


if __name__ == "__main__":
    main(pathlib.Path(sys.argv[1]))
