"""Analytic limits of the model that the collocation must reproduce.

* Drag only, no gravity: with a constant drag area C, dv/dt = -rho v^2 C / (2 m), so
  v(t) = v_s / (1 + t / tau) with tau = 2 m / (rho C v_s), and theta stays constant.
* No drag and no gravity: Eq 22 is then d(m_T v)/dt = 0, so v(T) = m_T(T_0) v_s / m_T(T) does
  not depend on t_f, and Eq 27 gives t_f by one quadrature.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from casadi_shock import solve_parameters
from casadi_shock.physics import equations
from casadi_shock.physics.published import COMBINATIONS

#: The package's stated accuracy (t_f and F_max against an independent solver, 1e-7); the
#: histories between collocation points are held to it too.
RELATIVE = 1e-7


@pytest.fixture
def g12d(combination, g12d_problem):
    return g12d_problem.with_combination(combination).parameters()


def drag_only_phase(solution, T0):
    history = solution.history
    inside = history.T <= T0
    # T_0 appears twice; the first is the end of the drag-only phase.
    first_end = np.argmax(history.T >= T0) + 1
    return {name: values[:first_end][inside[:first_end]] for name, values in history.columns().items()}


def test_drag_only_velocity_has_its_closed_form(g12d):
    params = g12d.replace(gravity=0.0, load_drag_area=10.0, drag_only_until=0.3)
    solution = solve_parameters(params)
    drag_area = params.load_drag_area + equations.initial_drag_area(params)
    tau = 2 * equations.physical_mass(params) / (params.density * drag_area * params.velocity)
    phase = drag_only_phase(solution, params.drag_only_until)
    expected = params.velocity / (1 + phase["time"] / tau)
    assert len(phase["time"]) > 10
    np.testing.assert_allclose(phase["velocity"], expected, rtol=RELATIVE)
    np.testing.assert_allclose(phase["angle"], 90.0, rtol=RELATIVE)
    drag = 0.5 * params.density * expected**2 * drag_area
    np.testing.assert_allclose(phase["force"], drag, rtol=RELATIVE)


def test_without_drag_or_gravity_momentum_is_conserved_and_t_f_is_a_quadrature(g12d):
    params = g12d.replace(gravity=0.0, drag_coefficient=0.0, load_drag_area=0.0)
    T0 = params.drag_only_until
    momentum = equations.total_mass(params, equations.area_ratio(params, T0)) * params.velocity

    def velocity(T):
        return momentum / equations.total_mass(params, equations.area_ratio(params, T))

    inflow, _ = quad(
        lambda T: equations.continuity_integrand(params, T, velocity(T)),
        T0,
        1,
        epsabs=0,
        epsrel=1e-13,
        limit=200,
    )
    filling_time = equations.volume_to_fill(params) / inflow

    solution = solve_parameters(params)
    assert solution.filling_time == pytest.approx(filling_time, rel=RELATIVE)
    assert solution.final_velocity == pytest.approx(velocity(1.0), rel=RELATIVE)
    history = solution.history
    inflating = np.flatnonzero(history.T >= T0)[1:]
    expected = [velocity(T) for T in history.T[inflating]]
    np.testing.assert_allclose(history.velocity[inflating], expected, rtol=RELATIVE)
    # Eq 28 with g = 0: F = -m_s dv/dt, the load's share of the momentum handed to the air
    T = history.T[inflating][1:-1]
    step = 1e-6
    slope = [(velocity(t + step) - velocity(t - step)) / (2 * step) for t in T]
    expected_force = -params.load_mass * np.array(slope) / solution.filling_time
    np.testing.assert_allclose(history.force[inflating][1:-1], expected_force, rtol=1e-6)


def test_every_combination_is_covered():
    assert sorted(COMBINATIONS) == [1, 4, 5, 6, 11]


def test_the_skirt_geometry_is_eq17_where_the_skirt_follows_eq18(g12d):
    """The model's V(D_p; d_s): with d_s = d of Eq 18 the crown plus the frustum from the skirt is
    Eq 17's crown plus outer cone less inner cone, at every D_p the canopy takes."""
    p = g12d
    for Dp in np.linspace(0.05, 1.0, 12) * float(equations.steady_projected_diameter(p)):
        d = float(equations.inlet_diameter(p, Dp))
        assert float(equations.skirt_volume(p, Dp, d)) == pytest.approx(
            float(equations.canopy_volume(p, Dp)), rel=1e-12
        )
        # a reefing line wider than the skirt leaves it alone; a narrower one holds it
        assert float(equations.reefed_skirt_diameter(p, Dp, 2 * d)) == d
        assert float(equations.reefed_skirt_diameter(p, Dp, 0.5 * d)) == 0.5 * d
        # a skirt held in, its cloth at the same slant, closes a shallower, narrower frustum;
        # where the cloth cannot reach that far in, the frustum is imaginary (bad input)
        held = float(equations.skirt_volume(p, Dp, 0.5 * d))
        cloth = float(equations.slant_length(p, Dp)) - p.line_length
        if cloth > (Dp - 0.5 * d) / 2:
            assert held < float(equations.canopy_volume(p, Dp))
        else:
            assert np.isnan(held)
