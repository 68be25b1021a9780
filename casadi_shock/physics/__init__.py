"""The report's physics: its equations (:mod:`.equations`), an opening's segments as CasADi
Functions (:mod:`.phases`, :mod:`.stages`), a case's numbers as the equations see them
(:mod:`.parameters`) and the published data (:mod:`.published`); no problem files, meshes or solvers.
"""
