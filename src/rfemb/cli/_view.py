"""`rfemb view MODEL`: the 3D viewer in the browser, live or as a recording (:mod:`rfemb.view`, the ``view`` extra).

rfemb.view is imported only when the command runs, so that ``rfemb`` works without viser;
without it the command says how to install the extra and exits with status 2.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from rfemb.analysis import Scenario
from rfemb.io import load_result, log_drives, read_robot_log
from rfemb.io._robotlog import motion_span
from rfemb.validation._replay import robot_joints

from ._common import InputError, add_model_arguments, finite, output_directory, positive_int, scenario_of

INSTALL_HINT = "rfemb view needs the view extra (viser): pip install 'rfemb[view]'"


def register(sub) -> None:
    """Add the `view` subcommand to the subparsers `sub`."""
    p = sub.add_parser("view", help="show robot and beam in 3D in the browser (live, or --export a recording)")
    add_model_arguments(p)
    p.add_argument("--result", type=Path, metavar="FILE", help="show a stored result (rfemb simulate --out) instead")
    p.add_argument(
        "--replay",
        type=Path,
        metavar="LOG",
        help="show the beam under a robot log's motion (as `rfemb replay` runs it)",
    )
    p.add_argument(
        "--port", type=positive_int("--port"), metavar="P", help="TCP port on 127.0.0.1 (default: a free one)"
    )
    p.add_argument("--no-browser", action="store_true", help="do not open the page in the default browser")
    p.add_argument(
        "--magnify",
        type=finite("--magnify"),
        default=10.0,
        metavar="K",
        help="bending drawn K times (1-100, default 10)",
    )
    p.add_argument(
        "--export", type=Path, metavar="DIR", help="write DIR/index.html, a recording that opens offline, and exit"
    )
    p.set_defaults(run=run)


def _viewer_module():
    try:
        import viser  # noqa: F401
    except ImportError:
        raise InputError(INSTALL_HINT) from None
    import rfemb.view

    return rfemb.view


def replayed(scenario: Scenario, path: Path) -> Scenario:
    """`scenario` driven by the robot log at `path` (its first driven joints follow the commanded
    motion, :func:`rfemb.io.log_drives`), from t = 0 to the log's end; phase B is the logged motion."""
    log = read_robot_log(path)
    drives = scenario.drives | dict(zip(robot_joints(scenario.model, scenario.drives, log.joints), log_drives(log)))
    span = motion_span(log)
    start, stop = (0.0, 0.0) if span is None else (float(log.t[span[0]]), float(log.t_stop))
    return dataclasses.replace(
        scenario,
        name=f"{scenario.name} · {log.name}",
        drives=drives,
        braking_time=None,
        equivalent_time=None,
        t_brake=start,
        t_stop=stop,
        t_end=float(log.t[-1]),
        solver=scenario.solver | {"method": "modal-radau"},  # as rfemb replay: the logged motion is not modal's
    )


def run(args) -> int:
    """Run `rfemb view`; returns the exit status."""
    view = _viewer_module()
    if not 1.0 <= args.magnify <= 100.0:
        raise InputError(f"--magnify must lie in [1, 100], got {args.magnify:g}")
    if args.replay is not None and args.result is not None:
        raise InputError("give --result or --replay, not both")
    if args.port is not None and args.port > 65535:
        raise InputError(f"--port must be at most 65535, got {args.port}")
    scenario = scenario_of(args)
    if args.replay is not None:
        scenario = replayed(scenario, args.replay)
    result = load_result(args.result) if args.result is not None else None
    if args.export is not None:
        directory = output_directory(args.export)
        motion = view.simulate_motion(scenario) if result is None else view.motion_of(scenario, result)
        path = view.export_recording(scenario, motion, directory, magnification=args.magnify)
        print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB): open it in a browser, no Python needed")
        return 0
    viewer = view.serve(scenario, result, port=args.port, open_browser=not args.no_browser, magnification=args.magnify)
    print(f"rfemb view: {scenario.name} at {viewer.url} (Ctrl-C stops)", flush=True)
    viewer.wait()
    return 0
