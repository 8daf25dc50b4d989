"""The paper's study reproduced: its scenarios, figures, report and comparisons (docs/report.md).

The paper's two scenarios, :func:`planar` and :func:`spatial` (the beam of
:data:`PLANAR_BEAM`), and what it reports, :data:`PAPER`. :func:`make_figures` is
`rfemb figures`: it simulates the paper's cases, computes the report's numbers
(:func:`compute_numbers`, a :class:`StudyNumbers`), draws every figure and the animation,
and writes the Markdown report (:func:`write_report`), returning a :class:`FiguresResult`.
:func:`explain` puts in words why an optimum braking length is not n·T₁. :func:`plot_sweep`
draws a braking sweep (also `rfemb sweep --plot`), with :class:`SweepMark` points. The
studies of the planar beam: :func:`classical_vs_modified` (:class:`ComparisonResult`),
:func:`discretisation_study` (:class:`DiscretisationCase` per section count; against
:func:`euler_bernoulli_frequencies`) and :func:`stiffness_study` (:class:`StiffnessStudy` of
:class:`StiffnessCase`, each with two :class:`BrakingPick`), `rfemb stiffness-study`.

Modules: ``_scenarios`` (the scenarios), ``_cases`` (the computed numbers), ``_plots`` (the
matplotlib figures), ``_animation`` (the GIF), ``_report`` (the report's templates),
``_explain`` (the optimum's explanation), ``_format`` (numbers in titles and text),
``_figures`` (the whole run), ``_comparisons`` (classical vs modified RFE, discretisation),
``_stiffness_study`` (where tuning pays off).
"""

from typing import TYPE_CHECKING

from rfemb._lazy import lazy_exports

if TYPE_CHECKING:  # imported on first use (rfemb._lazy): a command loads only the modules it needs
    from rfemb.paper._cases import StudyNumbers as StudyNumbers
    from rfemb.paper._cases import compute_numbers as compute_numbers
    from rfemb.paper._comparisons import ComparisonResult as ComparisonResult
    from rfemb.paper._comparisons import DiscretisationCase as DiscretisationCase
    from rfemb.paper._comparisons import classical_vs_modified as classical_vs_modified
    from rfemb.paper._comparisons import discretisation_study as discretisation_study
    from rfemb.paper._comparisons import euler_bernoulli_frequencies as euler_bernoulli_frequencies
    from rfemb.paper._explain import explain as explain
    from rfemb.paper._figures import FiguresResult as FiguresResult
    from rfemb.paper._figures import make_figures as make_figures
    from rfemb.paper._plots import SweepMark as SweepMark
    from rfemb.paper._plots import plot_sweep as plot_sweep
    from rfemb.paper._report import write_report as write_report
    from rfemb.paper._scenarios import PAPER as PAPER
    from rfemb.paper._scenarios import PLANAR_BEAM as PLANAR_BEAM
    from rfemb.paper._scenarios import planar as planar
    from rfemb.paper._scenarios import spatial as spatial
    from rfemb.paper._stiffness_study import BrakingPick as BrakingPick
    from rfemb.paper._stiffness_study import StiffnessCase as StiffnessCase
    from rfemb.paper._stiffness_study import StiffnessStudy as StiffnessStudy
    from rfemb.paper._stiffness_study import stiffness_study as stiffness_study

__all__ = [
    "PAPER",
    "PLANAR_BEAM",
    "planar",
    "spatial",
    "make_figures",
    "FiguresResult",
    "compute_numbers",
    "StudyNumbers",
    "write_report",
    "explain",
    "plot_sweep",
    "SweepMark",
    "classical_vs_modified",
    "ComparisonResult",
    "discretisation_study",
    "DiscretisationCase",
    "euler_bernoulli_frequencies",
    "stiffness_study",
    "StiffnessStudy",
    "StiffnessCase",
    "BrakingPick",
]

__getattr__, __dir__ = lazy_exports(__name__, __file__)
