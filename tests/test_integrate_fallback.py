"""simulate(..., fallback=...): what happens when a modal method does not apply.

* ``fallback="radau"`` (default) is today's behaviour, tested in test_modal.py and
  test_simulation.py: SciPy's Radau runs, one FallbackWarning, `result.fallback` says why.
* ``fallback="raise"`` raises :class:`ModalNotApplicable` (a SimulationError) instead, and
  warns nothing: why, for which method, at which time and state. For an assumption not
  tied to a time (an uncompiled drive) that is the start; for a failed step check, the
  step's time and state (a 1 ns braking of the small beam at 40 rad/s: past the stop the beam
  swings beyond the 0.5 rad sanity bound).
* Any other value is refused with a ModelError naming `fallback` and the allowed values.
"""

from __future__ import annotations

import pickle
import warnings

import numpy as np
import pytest

import rfemb
from rfemb._errors import FallbackWarning, ModelError, SimulationError
from rfemb.integrate import ModalNotApplicable, simulate
from rfemb.integrate._modal import MAX_DEFLECTION
from rfemb.integrate._simulate import FALLBACKS, initial_equilibrium
from rfemb.model import Braking, Locked, Prescribed, add_beam, beam_from_elements

SHAPE = np.array([1.0, -0.6, 0.4])
"""Deflection pattern of the small beam's three SDEs (times an amplitude, rad)."""


def small_beam() -> rfemb.model.Model:
    """A 3-section planar beam (k = 200 N·m/rad) on a revolute root; 4 joints, root first."""
    b = rfemb.model.TreeBuilder(gravity=(0.0, -9.81, 0.0))
    root = b.revolute("root", parent=None, axis="z")
    b.add_mass(root, mass=1.0, com=(0.0, 0.1, 0.0), inertia=np.eye(3) * 0.01)
    beam = beam_from_elements(
        length=0.6,
        sde_positions=[0.1, 0.3, 0.5],
        masses=[0.1, 0.2, 0.2, 0.1],
        perpendicular=[1e-4, 6e-4, 6e-4, 1e-4],
        axial=1e-6,
        stiffness=200.0,
        damping=0.05,
    )
    add_beam(b, beam, parent=root, axis="x", bending_axis="z", variant="planar", root="merge")
    return b.compile()


def _prescribed():
    return {0: Prescribed(lambda t: (0.5 * t, 0.5, 0.0))}


def _raised(*args, **options) -> ModalNotApplicable:
    """The ModalNotApplicable of simulate(*args, fallback="raise", **options); no warning may be issued."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ModalNotApplicable) as caught:
            simulate(*args, fallback="raise", **options)
    return caught.value


@pytest.mark.parametrize("method", ["modal", "modal-radau"])
def test_uncompiled_drive_raises_at_the_start(method):
    model = small_beam()
    err = _raised(model, _prescribed(), 0.2, t_start=0.05, method=method)
    assert isinstance(err, SimulationError)
    assert err.method == method and "Prescribed" in err.reason and "not compiled" in err.reason
    assert str(err).startswith(f"{method} integrator not applicable (drive Prescribed is not compiled")
    assert err.t == 0.05 and "at t = 0.05 s" in str(err)
    free = np.arange(1, model.n)
    np.testing.assert_array_equal(err.q[0], 0.5 * 0.05)  # the drive at t_start
    system = rfemb.dynamics.PartitionedSystem(model, _prescribed())
    np.testing.assert_array_equal(err.q[free], initial_equilibrium(system, 0.05))
    np.testing.assert_array_equal(err.qd[free], 0.0)


def test_the_reason_is_the_one_the_fallback_records():
    model = small_beam()
    err = _raised(model, _prescribed(), 0.2)
    with pytest.warns(FallbackWarning):
        result = simulate(model, _prescribed(), 0.2)
    assert result.method == "Radau" and result.fallback == err.reason


def test_large_initial_deflection_raises_at_the_first_step():
    model = small_beam()
    q0 = 0.9 * SHAPE
    err = _raised(model, {0: Locked(0.0)}, 0.1, q_free0=q0)
    assert err.method == "modal" and "deflection" in err.reason and f"{MAX_DEFLECTION}" in err.reason
    assert err.t == 0.0
    np.testing.assert_allclose(err.q[1:], q0, rtol=0, atol=1e-15)


def test_failed_check_after_the_stop_raises_at_its_time_and_state():
    model = small_beam()
    drives = {0: Braking(40.0, 0.05, 1e-9)}
    err = _raised(model, drives, 0.3)
    assert 0.05 < err.t < 0.3 and f"at t = {err.t:.6g} s" in err.reason
    system = rfemb.dynamics.PartitionedSystem(model, drives)
    deviation = err.q[system.free] - initial_equilibrium(system, err.t)  # from the split's reference
    assert np.abs(deviation).max() > 0.9 * MAX_DEFLECTION  # the state before the refused step
    np.testing.assert_array_equal(err.q[system.driven], system.driven_motion(err.t)[0])


def test_raise_changes_nothing_where_the_modal_method_applies_or_none_is_asked():
    model = small_beam()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        applies = simulate(model, {0: Locked(0.0)}, 0.2, fallback="raise")
        scipy = simulate(model, _prescribed(), 0.2, method="Radau", fallback="raise")
    default = simulate(model, {0: Locked(0.0)}, 0.2)
    assert applies.method == "modal" and applies.fallback is None
    np.testing.assert_array_equal(applies.q, default.q)
    assert scipy.method == "Radau" and scipy.fallback is None


@pytest.mark.parametrize("value", ["Radau", "error", None, True])
def test_fallback_is_validated(value):
    assert FALLBACKS == ("radau", "raise")
    with pytest.raises(ModelError, match=r"`fallback` must be one of 'radau', 'raise', got"):
        simulate(small_beam(), {0: Locked(0.0)}, 0.1, fallback=value)


def test_error_pickles_with_its_fields():
    """Errors of a case cross process boundaries (a study's workers)."""
    err = _raised(small_beam(), _prescribed(), 0.1)
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is ModalNotApplicable and str(back) == str(err)
    assert (back.method, back.reason, back.t) == (err.method, err.reason, err.t)
    np.testing.assert_array_equal(back.q, err.q)
    np.testing.assert_array_equal(back.qd, err.qd)
