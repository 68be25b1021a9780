"""Unknown inputs estimated from tests: :func:`calibrate` (in :mod:`.estimation`) with its
settings, :class:`CalibrationOptions` (:mod:`.options`); the ``ipopt`` method's one problem in
:mod:`.problem`, solved in the rounds of :mod:`.rounds`; the result, :class:`Calibration`, and
its statistics in :mod:`.result`.
"""

from casadi_shock.analysis.calibration.estimation import calibrate
from casadi_shock.analysis.calibration.options import CalibrationOptions
from casadi_shock.analysis.calibration.result import Calibration

__all__ = ["Calibration", "CalibrationOptions", "calibrate"]
