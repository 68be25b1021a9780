"""Unknown inputs estimated from tests: :func:`calibrate` (:mod:`.estimation`), its
:class:`CalibrationOptions` (:mod:`.options`) and :class:`Calibration` (:mod:`.result`); the
``ipopt`` method's one problem in :mod:`.problem`, solved in the rounds of :mod:`.rounds`."""

from casadi_shock.analysis.calibration.estimation import calibrate
from casadi_shock.analysis.calibration.options import CalibrationOptions
from casadi_shock.analysis.calibration.result import Calibration

__all__ = ["Calibration", "CalibrationOptions", "calibrate"]
