"""The ``rfemb`` command line (DESIGN §4): one private module per subcommand.

Bad input prints one line on stderr and exits with status 2; a numerical failure prints
one line naming the time and exits with status 1.
"""

from __future__ import annotations

import os
import sys
import warnings

from rfemb._errors import ModelError, SimulationError
from rfemb._version import __version__

from . import _check, _export, _figures, _modes, _optimize, _robustness, _simulate, _stops, _study, _sweep
from ._common import InputError, Parser

__all__ = ["main"]

SUBCOMMANDS = (_simulate, _modes, _sweep, _optimize, _figures, _export, _check, _study, _robustness, _stops)
"""Modules with ``register(subparsers)``; each sets ``run(args) -> int`` as default."""


def _parser() -> Parser:
    p = Parser(prog="rfemb", description="Robots carrying elastic beams: simulate the paper's scenarios.")
    p.add_argument("--version", action="version", version=f"rfemb {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser)
    for command in SUBCOMMANDS:
        command.register(sub)
    return p


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    print(f"rfemb: warning: {message}", file=sys.stderr)


def main(argv=None) -> int:
    """Entry point of the ``rfemb`` console script; returns the exit status."""
    warnings.showwarning = _one_line_warning
    try:
        args = _parser().parse_args(argv)
        return args.run(args)
    except (InputError, ModelError) as err:
        print(f"rfemb: error: {err}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # stdout closed early (piped into `head`): stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except OSError as err:  # an output path that cannot be written
        print(f"rfemb: error: {err.strerror or err}: {err.filename or ''}".rstrip(": "), file=sys.stderr)
        return 2
    except SimulationError as err:
        print(f"rfemb: simulation failed: {err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
