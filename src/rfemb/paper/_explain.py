"""Why the optimum braking length is not n·T₁, in words (`rfemb optimize`, the report).

:func:`explain` fills :data:`EXPLANATION` from a :class:`rfemb.analysis.BrakingOptimum`
and its :class:`rfemb.analysis.Diagnosis`; :class:`Offset` holds the few numbers the
text prints that are not fields of those (unit conversions and differences).
"""

from __future__ import annotations

from dataclasses import dataclass

from rfemb.analysis import BrakingOptimum

__all__ = ["EXPLANATION", "Offset", "explain"]

EXPLANATION = """\
{prefix}{where} is at {opt.braking_time:.5f} s, {v.shift_ms:+.2f} ms from {estimate} \
(T₁ = {v.period_ms:.3f} ms at the final pose). The robot linearised at the final pose and driven only by the \
constant deceleration (the estimate's assumptions, plus damping ζ₁ = {d.damping_ratio:.4f} and every mode) has \
its minimum at {d.linear_optimum:.5f} s ({v.linear_shift_ms:+.2f} ms). The other {v.rest_ms:+.2f} ms come from \
what that model leaves out. Mainly the load of the speed itself: at the braking start the centrifugal and \
gyroscopic loads deflect the tip by {v.speed_mm:.3g} mm, against {v.decel_mm:.3g} mm under the deceleration, and \
that load fades with the speed² during braking instead of stepping on and off with the deceleration. The modes \
also shift with the pose and speed (f₁ = {d.frequency_start_hz:.4f} Hz at the braking start, \
{d.frequency_stop_hz:.4f} Hz after the stop), and gravity turns with the arm. The residual is not zero at the \
optimum ({v.value:.4g} {v.unit}; the linear model leaves {v.linear_value:.4g} {v.unit} at its own optimum): by \
the time braking stops, the first-mode vibration excited when it started has decayed to \
{d.decay_during_braking:.3f} of its size, so the stop's excitation cannot cancel it exactly, and the higher modes \
do not cancel at the same length.{bound}"""
"""The explanation; fields: `opt` (the optimum), `d` (its diagnosis), `v` (:class:`Offset`)
and the fragments `prefix`, `where`, `estimate`, `bound` chosen by :func:`explain`."""

NAMED = "{name}: "
"""Prefix naming the scenario."""

WHERE = {False: "the residual's local minimum", True: "the smallest residual in the allowed interval"}
"""What the optimum is, by `at_bound`."""

ESTIMATE = "{opt.mode_number}·T₁ = {opt.estimate:.5f} s"
"""The estimate, a multiple of T₁ inside the allowed interval."""

CLIPPED_ESTIMATE = (
    "the estimate {opt.estimate:.5f} s (no multiple of T₁ lies in the interval; "
    "{opt.mode_number}·T₁ = {v.multiple:.5f} s, clipped)"
)
"""The estimate when no multiple of T₁ lies in the allowed interval."""

AT_BOUND = " The optimum lies on a limit of the allowed interval [{opt.bounds[0]:.5f}, {opt.bounds[1]:.5f}] s."
"""Appended when the optimum sits on a limit."""


@dataclass(frozen=True)
class Offset:
    """The numbers of :data:`EXPLANATION` that are not fields of the optimum or its diagnosis.

    Attributes:
      shift_ms: optimum - estimate, ms.  linear_shift_ms: the linear model's optimum - estimate, ms.
      rest_ms: optimum - the linear model's optimum, ms.  period_ms: T₁, ms.
      multiple: n·T₁, s.  clipped: the estimate is not n·T₁ (clipped to the interval).
      speed_mm, decel_mm: tip deflections by the speed and by the deceleration, mm.
      value, linear_value: the objective at the optimum and the linear model's at its own, in `unit`.
      unit: "mm" (tip) or "mrad" (joint).
    """

    shift_ms: float
    linear_shift_ms: float
    rest_ms: float
    period_ms: float
    multiple: float
    clipped: bool
    speed_mm: float
    decel_mm: float
    value: float
    linear_value: float
    unit: str

    @classmethod
    def of(cls, opt: BrakingOptimum) -> Offset:
        """The numbers of `opt` and its diagnosis."""
        d = opt.diagnosis
        multiple = opt.mode_number * opt.period
        return cls(
            shift_ms=(opt.braking_time - opt.estimate) * 1e3,
            linear_shift_ms=(d.linear_optimum - opt.estimate) * 1e3,
            rest_ms=(opt.braking_time - d.linear_optimum) * 1e3,
            period_ms=opt.period * 1e3,
            multiple=multiple,
            clipped=abs(opt.estimate - multiple) > 1e-9,
            speed_mm=d.speed_deflection * 1e3,
            decel_mm=d.decel_deflection * 1e3,
            value=opt.value * 1e3,
            linear_value=d.linear_value * 1e3,
            unit="mm" if opt.objective == "tip" else "mrad",
        )


def explain(opt: BrakingOptimum, name: str = "") -> str:
    """Why the optimum differs from n·T₁ and why its residual is not zero, from the computed numbers.

    Args:
      opt: the result of :func:`rfemb.analysis.optimize_braking`.
      name: the scenario's name, printed first ("" for none).
    """
    fields = {"opt": opt, "d": opt.diagnosis, "v": Offset.of(opt)}
    return EXPLANATION.format(
        **fields,
        prefix=NAMED.format(name=name) if name else "",
        where=WHERE[bool(opt.at_bound)],
        estimate=(CLIPPED_ESTIMATE if fields["v"].clipped else ESTIMATE).format(**fields),
        bound=AT_BOUND.format(**fields) if opt.at_bound else "",
    )
