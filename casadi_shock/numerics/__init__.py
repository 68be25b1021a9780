"""The numerics of the solve: the discretisation (:mod:`.mesh`, :mod:`.basis`), the collocation
equations with t_f a decision variable (:mod:`.transcription`), their initial guess
(:mod:`.guess`), the interval polynomials (:mod:`.interpolation`), the force's maximum
(:mod:`.peaks`), the implicit function theorem (:mod:`.implicit`) and mapped calls
(:mod:`.mapped`).

Nothing here calls a solver or knows of problem files: everything is a CasADi Function of the
decision vector w and the parameter vector p of :mod:`casadi_shock.physics.parameters`.
"""
