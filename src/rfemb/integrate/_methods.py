"""The integration methods :func:`rfemb.integrate.simulate` accepts, in a module without kernels.

Readers of model files and the command line check a method's name against these without loading the
integrators (and Numba): ``rfemb check`` imports this module, not :mod:`rfemb.integrate._simulate`.
"""

from __future__ import annotations

__all__ = ["SCIPY_METHODS", "METHODS", "ENERGY_METHODS", "FALLBACKS", "energy_rule_error"]

SCIPY_METHODS = ("Radau", "BDF", "LSODA", "DOP853", "RK45")
"""SciPy's ``solve_ivp`` methods."""
METHODS = ("modal", "modal-radau") + SCIPY_METHODS
"""Integration methods accepted by :func:`rfemb.integrate.simulate`."""
ENERGY_METHODS = ("modal-radau",)
"""The methods with an energy step rule, :func:`rfemb.integrate.simulate`'s `energy_tol` (their
:class:`rfemb.integrate._simulate.ModalMethod` names its keyword)."""
FALLBACKS = ("radau", "raise")
"""What :func:`rfemb.integrate.simulate` does when a modal method does not apply: run SciPy's Radau, or raise."""


def energy_rule_error(method: str) -> str | None:
    """Why `energy_tol` cannot go with `method` (None: it can)."""
    if method in ENERGY_METHODS:
        return None
    return f"is the step rule of method {' and '.join(map(repr, ENERGY_METHODS))}; got method {method!r}"
