"""Validation against measurements: robot logs replayed on a model, the residual metric of the
logged torques, and the beam identified from them (docs/validation.md)."""

from typing import TYPE_CHECKING

from rfemb._lazy import lazy_exports

if TYPE_CHECKING:  # imported on first use (rfemb._lazy): a command loads only the modules it needs
    from rfemb.validation._identify import Identified as Identified
    from rfemb.validation._identify import fit_measurement as fit_measurement
    from rfemb.validation._identify import identify as identify
    from rfemb.validation._measurement import Measurement as Measurement
    from rfemb.validation._measurement import measurement_of as measurement_of
    from rfemb.validation._metric import TorqueResidual as TorqueResidual
    from rfemb.validation._metric import band_passed as band_passed
    from rfemb.validation._metric import fit_error as fit_error
    from rfemb.validation._metric import torque_residual as torque_residual
    from rfemb.validation._replay import Replay as Replay
    from rfemb.validation._replay import metric_stop as metric_stop
    from rfemb.validation._replay import replay as replay

__all__ = [
    "TorqueResidual",
    "torque_residual",
    "band_passed",
    "fit_error",
    "Replay",
    "replay",
    "metric_stop",
    "Identified",
    "identify",
    "Measurement",
    "measurement_of",
    "fit_measurement",
]

__getattr__, __dir__ = lazy_exports(__name__, __file__)
