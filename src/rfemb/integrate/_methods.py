"""The integration methods :func:`rfemb.integrate.simulate` accepts, in a module without kernels.

Readers of model files and the command line check a method's name against these without loading the
integrators (and Numba): ``rfemb check`` imports this module, not :mod:`rfemb.integrate._simulate`.
"""

from __future__ import annotations

__all__ = ["SCIPY_METHODS", "METHODS", "FALLBACKS"]

SCIPY_METHODS = ("Radau", "BDF", "LSODA", "DOP853", "RK45")
"""SciPy's ``solve_ivp`` methods."""
METHODS = ("modal", "modal-radau") + SCIPY_METHODS
"""Integration methods accepted by :func:`rfemb.integrate.simulate`."""
FALLBACKS = ("radau", "raise")
"""What :func:`rfemb.integrate.simulate` does when a modal method does not apply: run SciPy's Radau, or raise."""
