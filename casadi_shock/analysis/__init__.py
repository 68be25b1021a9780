"""What users do with solves: exact sensitivities (:mod:`.sensitivity`), the report's inflow
extraction (:mod:`.extraction`), fitting the area polynomial to a force trace (:mod:`.fitting`,
its IPOPT problems in :mod:`.fit_problem`, their data in :mod:`.fit_objectives` and its result
in :mod:`.fit_result`) and the report's Tables I and II (:mod:`.report`)."""
