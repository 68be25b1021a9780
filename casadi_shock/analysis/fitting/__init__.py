"""Fitting the area polynomial (and optionally the inflow) to a measured force trace.

:func:`fit_area` (in :mod:`.fit`) with its settings, :class:`FitOptions` (:mod:`.options`); its
IPOPT problems in :mod:`.problem`, their data in :mod:`.objectives`, and its result,
:class:`AreaFit`, in :mod:`.result`.
"""

from casadi_shock.analysis.fitting.fit import fit_area
from casadi_shock.analysis.fitting.options import FitOptions
from casadi_shock.analysis.fitting.result import AreaFit

__all__ = ["AreaFit", "FitOptions", "fit_area"]
