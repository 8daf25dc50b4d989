"""The 3D viewer (the ``view`` extra, viser): robot and beam in the browser, live and recorded.

:func:`serve` starts a viewer of a scenario (a :class:`Viewer`: time slider, play/pause and
speed, deflection magnification, phases, plots, and for braking drives the braking-length,
damping and stiffness sliders that re-simulate); :func:`export_recording` writes a
self-contained HTML recording. Underneath, without viser: :func:`layout_of` (what is drawn of
a model, a :class:`Layout` with the beam's :class:`BeamLook`), :func:`poses` (where every part
is at given joint coordinates, :class:`Poses`, with rfemb's own kinematics) and
:class:`Motion` (a motion on the display grid, from :func:`simulate_motion` or
:func:`motion_of` a result).

Modules: ``_layout`` (links, elements, cross-section), ``_poses`` (kinematics, magnification),
``_motion`` (samples, phases, residual), ``_scene`` (the viser scene nodes), ``_viewer`` (the
server and its panel), ``_live`` (the parameter sliders), ``_export`` (the recording).
"""

from typing import TYPE_CHECKING

from rfemb._lazy import lazy_exports

if TYPE_CHECKING:  # imported on first use (rfemb._lazy): a command loads only the modules it needs
    from rfemb.view._export import export_recording as export_recording
    from rfemb.view._layout import BeamLook as BeamLook
    from rfemb.view._layout import Layout as Layout
    from rfemb.view._layout import layout_of as layout_of
    from rfemb.view._motion import Motion as Motion
    from rfemb.view._motion import motion_of as motion_of
    from rfemb.view._motion import simulate_motion as simulate_motion
    from rfemb.view._poses import Poses as Poses
    from rfemb.view._poses import poses as poses
    from rfemb.view._viewer import Viewer as Viewer
    from rfemb.view._viewer import serve as serve

__all__ = [
    "serve",
    "Viewer",
    "export_recording",
    "Motion",
    "motion_of",
    "simulate_motion",
    "Layout",
    "BeamLook",
    "layout_of",
    "Poses",
    "poses",
]

__getattr__, __dir__ = lazy_exports(__name__, __file__)
