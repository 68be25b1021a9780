"""What users do with solves: exact sensitivities (:mod:`.sensitivity`), the report's inflow
extraction (:mod:`.extraction`), fitting the area polynomial to a force trace (the package
:mod:`.fitting`), calibrating unknown inputs to tests (the package :mod:`.calibration`) and the
report's Tables I and II (:mod:`.report`)."""
