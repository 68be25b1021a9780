"""The numerics of the solve: discretisation, collocation equations, guess, interpolation, peaks.

Nothing here calls a solver or knows of problem files: everything is a CasADi Function of the
decision vector w and the parameter vector p (:mod:`casadi_shock.physics.parameters`).
"""
