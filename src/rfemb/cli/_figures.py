"""`rfemb figures --out DIR`: the paper's study reproduced (DESIGN §4).

Writes into DIR the PNG and PDF of Figs. 8, 9, 10, 12, 13 and of the c = 1 and c = 5
sweeps, the GIF of the planar motion, and the Markdown report (DIR/report.md, or
`--report PATH`; its image links are relative to the report's own directory). Needs the
``plot`` extra (matplotlib).
"""

from __future__ import annotations

import importlib.util
import os
import sys
import time
from pathlib import Path

from ._common import InputError, output_directory

__all__ = ["register", "run"]


def register(sub) -> None:
    """Add the `figures` subcommand to the subparsers `sub`."""
    p = sub.add_parser(
        "figures",
        help="the paper's figures, sweeps, an animation and the comparison report",
        description="Simulate the paper's cases and write into DIR: fig08..fig13 and sweep_planar_c1/c5 as PNG "
        "and PDF, planar_motion.gif, and report.md (the paper's numbers and rfemb's side by side, "
        "the discretisation and classical-vs-modified tables). Full run: about two minutes.",
    )
    p.add_argument(
        "--out", type=Path, required=True, metavar="DIR", help="directory for the images (created if missing)"
    )
    p.add_argument(
        "--report",
        type=Path,
        metavar="PATH",
        help="write the report here instead of DIR/report.md (image links relative to PATH's directory; "
        "e.g. --out docs/figures --report docs/report.md)",
    )
    p.add_argument(
        "--quick", action="store_true", help="coarse sweeps and studies, a short GIF: for tests, numbers less precise"
    )
    p.set_defaults(run=run)


def _report_path(path: Path | None) -> Path | None:
    if path is None:
        return None
    if path.is_dir():
        raise InputError(f"--report: {str(path)!r} is a directory; give a file path such as report.md")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"--report: directory {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"--report: directory {str(parent)!r} is not writable")
    return path


def run(args) -> int:
    """Run `rfemb figures`; returns the exit status."""
    start = time.perf_counter()
    if importlib.util.find_spec("matplotlib") is None:
        raise InputError("figures needs matplotlib: pip install 'rfemb[plot]'")
    report = _report_path(args.report)
    out = output_directory(args.out)
    from rfemb.paper import make_figures

    tty = sys.stderr.isatty()

    def progress(step: str) -> None:
        if tty:
            sys.stderr.write(f"figures: {step} ({time.perf_counter() - start:.0f} s)\n")
            sys.stderr.flush()

    command = (
        "rfemb figures --out "
        + out.as_posix()
        + (f" --report {report.as_posix()}" if report else "")
        + (" --quick" if args.quick else "")
    )
    result = make_figures(out, quick=args.quick, report=report, progress=progress, command=command)
    for paths in result.files.values():
        for p in paths:
            print(f"{p}  {p.stat().st_size / 1024:.0f} KiB")
    print(f"{result.report}  {result.report.stat().st_size / 1024:.0f} KiB")
    print(f"figures and report written in {time.perf_counter() - start:.1f} s")
    return 0
