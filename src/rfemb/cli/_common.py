"""Shared pieces of the command line: one-line errors, number parsing, scenario defaults."""

from __future__ import annotations

import argparse
import math

from ..scenarios import SCENARIOS

__all__ = ["InputError", "Parser", "finite", "scenario_defaults", "DEFAULTS"]

DEFAULTS = {"planar": {"braking": 0.509, "damping": 1.0}, "spatial": {"braking": 2.0, "damping": 10.0}}
"""Default braking length (s) and SDE damping (N·m·s/rad) of each scenario."""


class InputError(Exception):
    """Bad command-line input; the message is printed as one line."""


class Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, no usage dump
        raise InputError(message)


def finite(kind: str):
    def convert(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{kind} must be a number, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{kind} must be finite, got {text!r}")
        return value

    return convert


def scenario_defaults(args) -> tuple[float, float]:
    """(braking, damping) from `args.scenario`, `args.braking`, `args.damping`, defaults filled in."""
    if args.scenario not in SCENARIOS:
        raise InputError(f"unknown scenario {args.scenario!r}; expected one of: {', '.join(SCENARIOS)}")
    defaults = DEFAULTS[args.scenario]
    braking = defaults["braking"] if getattr(args, "braking", None) is None else args.braking
    damping = defaults["damping"] if args.damping is None else args.damping
    return braking, damping
