"""Fitting the area polynomial (and optionally the inflow) to a measured force trace.

:func:`fit_area` (:mod:`.fit`), its :class:`FitOptions` (:mod:`.options`) and :class:`AreaFit`
(:mod:`.result`); its IPOPT problems in :mod:`.problem`, their data in :mod:`.objectives`.
"""

from casadi_shock.analysis.fitting.fit import fit_area
from casadi_shock.analysis.fitting.options import FitOptions
from casadi_shock.analysis.fitting.result import AreaFit

__all__ = ["AreaFit", "FitOptions", "fit_area"]
