"""Polynomial drives (`rfemb.model._drives`): the Piecewise drive and the compiled piece table.

* Piecewise against SciPy's own PPoly evaluation (q, q', q'' on every piece), held after
  its last breakpoint, continued before 0; its three constructors; every input error.
* Braking and Locked as piece tables: their exact pieces; the compiled table
  (`drive_table`, `driven_motion`) against the Python drives, bit for bit.
* Simulation: Piecewise drives run on the modal integrators with no fallback, equal to
  the equivalent Braking to round-off, and to SciPy's Radau within its tolerance.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy.interpolate import BPoly, CubicSpline, PPoly

import rfemb
from rfemb._errors import ModelError
from rfemb.analysis import residual_vibration
from rfemb.integrate import simulate
from rfemb.integrate._errors import ModalUnsupported
from rfemb.integrate._free_dynamics import drive_table, driven_motion
from rfemb.model import Braking, Locked, Piecewise, Prescribed, add_beam, beam_from_physics
from rfemb.paper import planar


def hermite(breaks, derivatives) -> PPoly:
    """The piecewise polynomial with the given (q, q', ...) at every breakpoint (SciPy's
    BPoly.from_derivatives), in the power basis."""
    return PPoly.from_bernstein_basis(BPoly.from_derivatives(breaks, derivatives))


# A quintic stop: C² at the interior breakpoints, at rest at the end, with q'' jumping to 0
# there (as Braking's does at its stop).
QUINTIC = hermite([0.0, 0.2, 0.5, 0.9], [[0.1, 1.5, 0.0], [0.4, 1.2, -3.0], [0.7, 0.6, -2.0], [0.85, 0.0, -1.0]])
# A cubic Hermite stop: C¹ only, q'' jumps at every breakpoint.
CUBIC = hermite([0.0, 0.3, 0.8], [[0.0, 2.0], [0.5, 1.0], [0.75, 0.0]])


def one_sided(pp: PPoly, i: int, tau: float) -> tuple[float, float, float]:
    """q, q', q'' of pp's piece i at local time tau (its own polynomial, any tau)."""
    c = pp.c[:, i]
    return tuple(float(np.polyval(np.polyder(c, k) if k else c, tau)) for k in range(3))


# --------------------------------------------------------------------------------------
# 1. Piecewise against SciPy


@pytest.mark.parametrize("pp", [QUINTIC, CUBIC], ids=["quintic", "cubic"])
def test_piecewise_matches_scipy_on_every_piece(pp):
    drive = Piecewise.from_ppoly(pp)
    t = np.linspace(-0.2, pp.x[-1], 301)[:-1]  # before 0: the first piece continues, as PPoly extrapolates
    got = np.array([drive(float(ti)) for ti in t])
    want = np.stack([pp(t), pp(t, 1), pp(t, 2)], axis=1)
    # the same polynomials in another order of operations: round-off of terms ≤ 1e2 (q'' of
    # a quintic, |c| τ^p summed), a few 1e-14
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    vector = np.stack(np.broadcast_arrays(*drive(t)), axis=1)
    np.testing.assert_array_equal(vector, got)  # arrays and single times: the same arithmetic
    assert drive.breakpoints == tuple(pp.x[1:]) and drive.duration == pp.x[-1]


@pytest.mark.parametrize("pp", [QUINTIC, CUBIC], ids=["quintic", "cubic"])
def test_piecewise_is_held_after_its_end(pp):
    drive = Piecewise.from_ppoly(pp)
    end = pp.x[-1]
    assert drive.end_value == pytest.approx(float(pp(end)), abs=1e-14)
    for t in (end, end + 1e-9, end + 0.3, end + 1e3):
        assert drive(t) == (drive.end_value, 0.0, 0.0)  # exactly at rest from the last breakpoint on
    left = drive(end, end - 1e-3)  # the last piece at its end: zero speed to round-off, q'' ≠ 0
    assert left[0] == pytest.approx(drive.end_value, abs=1e-15)
    assert abs(left[1]) <= 1e-13 and left[2] == pytest.approx(one_sided(pp, pp.x.size - 2, end - pp.x[-2])[2])


def test_piecewise_breakpoints_choose_the_piece():
    """At a breakpoint, `piece` chooses the side: the cubic's q'' jumps there, q and q' do not."""
    drive = Piecewise.from_ppoly(CUBIC)
    x = CUBIC.x[1]  # the interior breakpoint
    left, right = drive(x, x - 1e-3), drive(x)
    np.testing.assert_allclose(left, one_sided(CUBIC, 0, x), rtol=1e-14)
    np.testing.assert_allclose(right, one_sided(CUBIC, 1, 0.0), rtol=1e-14)
    assert left[0] == pytest.approx(right[0], rel=1e-15) and left[1] == pytest.approx(right[1], rel=1e-14)
    assert abs(left[2] - right[2]) > 1.0  # a real jump of q'', which the integrator restarts at


def test_polynomial_and_ppoly_constructors_agree_and_copy():
    x, c = QUINTIC.x.copy(), QUINTIC.c.copy()
    a, b = Piecewise.polynomial(x, c), Piecewise(QUINTIC)
    np.testing.assert_array_equal(a.pieces, b.pieces)
    c[:] = 0.0  # the drive keeps its own copy
    assert a(0.3) == b(0.3) and a(0.3)[0] != 0.0
    with pytest.raises(ValueError):
        a.pieces[0, 0] = 1.0  # the table is read-only


def test_tabulated_is_the_clamped_cubic_spline():
    t = np.array([0.0, 0.1, 0.25, 0.45, 0.6])
    q = np.array([0.2, 0.33, 0.5, 0.61, 0.63])
    drive = Piecewise.tabulated(t, q, speed_start=1.4)
    spline = CubicSpline(t, q, bc_type=((1, 1.4), (1, 0.0)))
    np.testing.assert_allclose([drive(ti)[0] for ti in t], q, rtol=0, atol=1e-15)  # through every sample
    assert drive(0.0)[1] == pytest.approx(1.4, rel=1e-14) and abs(drive(0.6, 0.59)[1]) <= 1e-13
    s = np.linspace(0.0, 0.6, 97)
    np.testing.assert_allclose(np.stack(drive(s)[:2]), np.stack([spline(s), spline(s, 1)]), rtol=0, atol=1e-14)
    assert drive(0.7) == (drive.end_value, 0.0, 0.0) and drive.end_value == pytest.approx(0.63, abs=1e-15)


BAD_PIECEWISE = [
    (([0.0, math.nan, 1.0], np.zeros((2, 2))), "`breaks` must be finite, got breaks[1] = nan"),
    (([0.0, 0.5, 0.5], np.zeros((2, 2))), "`breaks` must be strictly increasing, got breaks[2] = 0.5 after"),
    (([0.1, 1.0], np.zeros((2, 1))), "`breaks` must start at 0 s"),
    (([0.0], np.zeros((2, 0))), "`breaks` needs at least 2 values"),
    (([[0.0, 1.0]], np.zeros((2, 1))), "`breaks` must be a 1-D array, got shape (1, 2)"),
    ((["a", "b"], np.zeros((2, 1))), "`breaks` must be a 1-D array of numbers"),
    (([0.0, 1.0], np.zeros(2)), "`coefficients` must be a 2-D array, got shape (2,)"),
    (([0.0, 1.0], np.zeros((2, 2))), "`coefficients` must have shape (order + 1, 1) for 1 pieces, got (2, 2)"),
    (([0.0, 1.0], [[0.0], [math.inf]]), "`coefficients` must be finite, got coefficients[1, 0] = inf"),
    (
        ([0.0, 1.0, 2.0], [[0.0, 0.0], [1.0, 1.5]]),
        "q must be continuous, but at breaks[1] = 1 s it jumps from 1.0 to 1.5",
    ),
    (
        ([0.0, 1.0, 2.0], [[0.0, -0.25], [1.0, 0.5], [0.0, 1.0]]),  # q' 1 -> 0.5 at 1 s, then 0 at the end
        "q' must be continuous, but at breaks[1] = 1 s it jumps from 1.0 to 0.5",
    ),
    (
        ([0.0, 1.0], [[1.0], [0.0]]),
        "the speed at the last breakpoint (1 s) must be 0, since the joint is held there, got q' = 1.0",
    ),
]


@pytest.mark.parametrize("args, message", BAD_PIECEWISE)
def test_polynomial_rejects_bad_input(args, message):
    with pytest.raises(ModelError, match="^Piecewise") as info:
        Piecewise.polynomial(*args)
    assert message in str(info.value)


@pytest.mark.parametrize(
    "pp, message",
    [
        (np.zeros(3), "expected a scipy.interpolate.PPoly, got ndarray"),
        (PPoly(np.zeros((2, 1, 3)), [0.0, 1.0]), "`coefficients` must be a 2-D array, got shape (2, 1, 3)"),
        (PPoly(np.zeros((2, 1)), [1.0, 0.0]), "`breaks` must start at 0 s"),  # decreasing breakpoints
    ],
)
def test_from_ppoly_rejects_bad_input(pp, message):
    with pytest.raises(ModelError) as info:
        Piecewise.from_ppoly(pp)
    assert message in str(info.value)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"t": [0.0, 1.0, 2.0], "q": [0.0, 1.0]}, "`q` must have one sample per time (3), got 2"),
        ({"t": [0.5, 1.0], "q": [0.0, 1.0]}, "`t` must start at 0 s"),
        (
            {"t": [0.0, 2.0, 1.0], "q": [0.0, 1.0, 2.0]},
            "`t` must be strictly increasing, got t[2] = 1.0 after t[1] = 2.0",
        ),
        ({"t": [0.0, 1.0], "q": [0.0, math.nan]}, "`q` must be finite, got q[1] = nan"),
        ({"t": [0.0, 1.0], "q": [0.0, 1.0], "speed_start": math.nan}, "`speed_start` must be a finite number"),
        ({"t": [0.0, 1.0], "q": [0.0, 1.0], "speed_end": 0.2}, "`speed_end` must be 0 (the joint is held at its last"),
    ],
)
def test_tabulated_rejects_bad_input(kwargs, message):
    with pytest.raises(ModelError) as info:
        Piecewise.tabulated(**kwargs)
    assert message in str(info.value)


# --------------------------------------------------------------------------------------
# 2. Braking and Locked as pieces; the compiled table


def as_piecewise(braking: Braking) -> Piecewise:
    """Phases A and B of a Braking with t_brake > 0 as a Piecewise (SciPy's coefficient order)."""
    return Piecewise.polynomial([0.0, braking.t_brake, braking.t_stop], braking.pieces[:2, :0:-1].T)


def test_braking_and_locked_pieces_are_exact():
    w, t0, dt, s = 0.7, 0.6, 0.5, -0.2
    np.testing.assert_array_equal(
        Braking(w, t0, dt, s).pieces,
        [[0.0, s, w, 0.0], [t0, s + w * t0, w, -0.5 * w / dt], [t0 + dt, s + w * (t0 + 0.5 * dt), 0.0, 0.0]],
    )
    np.testing.assert_array_equal(Locked(0.7).pieces, [[0.0, 0.7]])
    # Braking's phases as a Piecewise: the same pieces, the hold value equal to round-off
    braking = Braking(w, t0, dt, s)
    same = as_piecewise(braking)
    np.testing.assert_array_equal(same.ppoly.c, [[0.0, -0.5 * w / dt], [w, w], [s, s + w * t0]])
    np.testing.assert_array_equal(same.pieces[:2], braking.pieces[:2])
    assert same.end_value == pytest.approx(braking.pieces[2, 1], rel=0, abs=1e-15)


def _mixed_drives():
    """Braking (from t = 0 too), Locked and Piecewise of degrees 3 and 5: the table pads them."""
    return [
        Braking(0.8, 0.4, 0.3, 0.1),
        Braking(-1.3, 0.0, 0.4),
        Locked(0.7),
        Piecewise.from_ppoly(QUINTIC),
        Piecewise.from_ppoly(CUBIC),
        Piecewise.tabulated([0.0, 0.5], [1.0, 1.2], speed_start=0.6),
    ]


def test_drive_table_layout_and_padding():
    drives = _mixed_drives()
    table = drive_table(drives)
    most = max(d.pieces.shape[0] for d in drives)
    assert table.shape == (len(drives), most, 7) and table.dtype == np.float64  # quintic: 6 coefficients
    for j, d in enumerate(drives):
        rows, width = d.pieces.shape
        np.testing.assert_array_equal(table[j, :rows, :width], d.pieces)
        assert np.all(table[j, :rows, width:] == 0.0) and np.all(table[j, rows:, 0] == np.inf)
    assert drive_table([]).shape == (0, 1, 2)
    with pytest.raises(ModalUnsupported, match="drive Prescribed is not compiled"):
        drive_table([Locked(0.0), Prescribed(lambda t: (t, 1.0, 0.0))])


def test_compiled_table_equals_python_drives_bit_for_bit():
    """Random times, on the piece of t and on a random other piece (extrapolated), and every
    breakpoint from both sides: the compiled kernel and the Python drives do the same
    operations, so they agree exactly, padding included."""
    drives = _mixed_drives()
    table = drive_table(drives)
    rng = np.random.default_rng(7)
    times = np.concatenate([rng.uniform(-0.5, 2.0, 400), [b for d in drives for b in d.breakpoints]])
    q, qd, qdd = (np.empty(len(drives)) for _ in range(3))
    for t in times:
        for piece in (t, t - 1e-9, rng.uniform(-0.5, 2.0)):
            driven_motion(table, float(t), float(piece), q, qd, qdd)
            want = np.array([d(float(t), float(piece)) for d in drives]).T
            np.testing.assert_array_equal(np.stack([q, qd, qdd]), want, err_msg=f"t={t!r} piece={piece!r}")


# --------------------------------------------------------------------------------------
# 3. Simulation


def small_beam():
    """(model, root): a driven revolute root, a 0.1 m arm, a 0.5 m two-section steel beam
    (modes 30 Hz, ζ 0.12 and 249 Hz, ζ 1.0 at the final pose)."""
    b = rfemb.model.TreeBuilder(gravity=(0.0, -9.81, 0.0))
    root = b.revolute("root", parent=None, axis="z")
    b.add_mass(root, mass=1.0, com=(0.05, 0.0, 0.0), inertia=rfemb.model.rod_inertia(1.0, 0.1, "x"))
    beam = beam_from_physics(0.5, 2, E=2e11, density=7850.0, diameter=0.01, damping=0.5)
    add_beam(b, beam, parent=root, origin=(0.1, 0.0, 0.0), axis="x", bending_axis="z")
    return b.compile(), root


def _modal(model, drives, t_end, **options):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a fallback would warn
        res = simulate(model, drives, t_end, **options)
    assert res.fallback is None and res.method == options.get("method", "modal")
    return res


def test_piecewise_equal_to_braking_simulates_identically():
    """The planar scenario with its Braking drives rewritten as Piecewise drives (the same
    pieces): the same result to round-off. The hold values differ by an ulp (the
    Piecewise's is its last piece at its end), and the final equilibrium is found anew for
    them, so the residual agrees to 1e-12 relative, not bit for bit."""
    sc = planar()
    drives = {j: as_piecewise(d) for j, d in sc.drives.items()}
    ref = _modal(sc.model, sc.drives, sc.t_end)
    got = _modal(sc.model, drives, sc.t_end)
    assert got.segments == ref.segments
    t = np.linspace(0.0, sc.t_end, 2001)
    np.testing.assert_allclose(got.free_state(t), ref.free_state(t), rtol=0, atol=1e-13)
    np.testing.assert_allclose(got.state(t)[0], ref.state(t)[0], rtol=0, atol=1e-14)
    vib = [residual_vibration(r, sc.window, frame=sc.tip_frame, vertical=sc.vertical) for r in (got, ref)]
    assert vib[0].tip_range == pytest.approx(vib[1].tip_range, rel=1e-12)


T_END = 1.0
"""s, the small beam's simulation: the quintic stop at 0.9 s, then 0.1 s at rest."""


@pytest.fixture(scope="module")
def quintic_reference():
    """(model, drives, SciPy Radau result with the Python drive, rtol 1e-8): ~2 s."""
    model, root = small_beam()
    drives = {root: Piecewise.from_ppoly(QUINTIC)}
    return model, drives, simulate(model, drives, T_END, method="Radau", rtol=1e-8, atol=1e-10)


def _relative_errors(got, want):
    """Largest error of the free angles and of their rates, each relative to its largest value."""
    nf = want.shape[1] // 2
    error = np.abs(got - want)
    return error[:, :nf].max() / np.abs(want[:, :nf]).max(), error[:, nf:].max() / np.abs(want[:, nf:]).max()


@pytest.mark.slow
@pytest.mark.parametrize("method, step", [("modal", 1e-3), ("modal-radau", 2.5e-4)])
def test_piecewise_stop_on_compiled_integrators_matches_scipy_radau(quintic_reference, method, step):
    """A quintic stop of the root on the small beam: the compiled integrators with the
    compiled table against SciPy's Radau with the Python drive, over the whole motion.

    Measured: modal at 1 ms 1.8e-9 (angles) and 2.9e-8 (rates); modal-radau at 0.25 ms
    1.9e-9 and 3.1e-7, against Radau's own error of ~1e-8 (rtol 1e-8 vs 1e-10). The steps
    are finer than the defaults: between its 10 ms steps the modal dense output of the
    stiff second mode errs by ~2 % of the largest rate when q'' varies within a step
    (q'' is piecewise constant in the paper's braking, where the defaults were tuned).
    """
    model, drives, ref = quintic_reference
    res = _modal(model, drives, T_END, method=method, max_step=step)
    assert res.segments == ref.segments and [b for _, b in res.segments][:3] == list(QUINTIC.x[1:])
    t = np.linspace(0.0, T_END, 1001)
    angles, rates = _relative_errors(res.free_state(t), ref.free_state(t))
    assert angles <= 1e-7 and rates <= 2e-6
    (root,) = drives
    np.testing.assert_array_equal(res.state(t)[0][:, root], [drives[root](ti)[0] for ti in t])


def test_piecewise_stop_at_the_default_step_after_the_stop(quintic_reference):
    """At its default step the modal integrator's state at the stop, and so the exact
    linear solution after it (what the residual vibration is measured on), agree with
    Radau to 1e-5 relative (measured 3.6e-7 for the angles, 4.7e-6 for the rates)."""
    model, drives, ref = quintic_reference
    res = _modal(model, drives, T_END)
    t = np.linspace(QUINTIC.x[-1], T_END, 201)
    angles, rates = _relative_errors(res.free_state(t), ref.free_state(t))
    assert angles <= 1e-5 and rates <= 1e-5
