"""The report's physics: its equations, one function each with its number (:mod:`.equations`),
the two phases of the opening as CasADi Functions (:mod:`.phases`), the numbers of a case as the
equations see them (:mod:`.parameters`) and the report's published data (:mod:`.published`).

Nothing here knows of problem files, meshes or solvers.
"""
