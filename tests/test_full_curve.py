"""The full model on a curve (issue 16, the diverging route): the route's plan curvature from the layout, the
quasi-static curve terms (centrifugal force on every body, the suspension's neutral position on the curve, the
yaw rate V/R in the creepages) and the diverging route of cn18 end to end.

References and tolerances:
- the lead curve of cn18 (padopt/layout/cn18.py: R = 1100 m tangent at the switch toe, x_T = 1.197 m; the
  stock rail's circle ends at 62.17 m): radius within 0.2 %, ends within 0.1 m (the seats are 0.6 m apart);
- free wheelsets rolling on a curve at low speed take the rolling-radius difference 2 b0 r0 / R (pure
  rolling, no yaw moment): within 3 % (measured -2.0 %: the spin moment and the unequal normal forces of the
  shifted wheelset, which the kinematic balance leaves out);
- steady curving: the wheel-rail lateral forces on the car sum to its mass times V^2 / R (the only lateral
  load), 1 % (measured 1e-9 in the quasi-static state, 1e-6 after the march);
- the march started from the quasi-static curving stays there (1e-8 m, rad);
- on the straight the new terms are absent: no curve terms on the main route, and a slot's curvature column
  of 0 gives the forces of the four-column call bit for bit.
"""
from __future__ import annotations

import numpy as np
import pytest

from padopt.dynamics.contact_path import RouteCurvature, route_curvature
from padopt.dynamics.full_march import contact_forces
from padopt.dynamics.full_model import (
    free_wheelsets,
    full_setup,
    neutral_position,
    rigid_plain_schedule,
    route_curve_terms,
    run_full_case,
    run_rigid,
    static_rigid,
)
from padopt.layout.cn18 import Geometry
from padopt.layout.load import load_layout

R = 1100.0


@pytest.fixture(scope="module")
def cn18():
    return load_layout("cn18")


def test_the_diverging_route_is_one_curve_of_the_layout_and_the_main_route_straight(cn18):
    assert route_curvature(cn18, "main").straight
    c = route_curvature(cn18, "diverging")
    geo = Geometry()
    stock_radius = geo.radius - geo.gauge / 2 - 0.0365  # the curved stock rail's centreline (A2)
    assert len(c.kappa) == 1 and -1.0 / c.kappa[0] == pytest.approx(stock_radius, rel=2e-3)
    assert c.x_from[0] == pytest.approx(geo.x_tangent, abs=0.1)
    assert c.x_to[0] == pytest.approx(geo.x_tangent + stock_radius * np.sin(geo.alpha), abs=0.1)
    theta, _ = c.integrals(np.array([100.0]))
    assert theta[0] == pytest.approx(-geo.alpha, rel=2e-3)  # the heading change across the lead curve


def test_the_neutral_position_is_the_car_straight_on_the_tangent_in_either_direction():
    setup = full_setup(5.0)
    car = setup.car
    x = np.array([[b.x_m for b in car.bodies]])
    curve = RouteCurvature(np.array([-30.0]), np.array([30.0]), np.array([1.0 / R]))
    q0, kappa = neutral_position(car, curve, x)
    back, _ = neutral_position(car, curve, -x, direction_sign=-1.0)  # the same car running -x
    lat = [car.dof_names.index(f"{b.name}_lateral") for b in car.bodies]
    yaw = [car.dof_names.index(f"{b.name}_yaw") for b in car.bodies]
    s = x[0]
    assert np.allclose(q0[0, lat], -s ** 2 / (2 * R), rtol=1e-12, atol=1e-15)  # the tangent lies outside
    assert np.allclose(q0[0, yaw], -s / R, rtol=1e-12, atol=1e-15)
    assert np.allclose(back, q0, rtol=1e-12, atol=1e-15) and np.all(kappa == 1.0 / R)


def test_free_wheelsets_on_a_curve_roll_at_the_radius_difference_of_the_curve():
    setup = free_wheelsets(full_setup(5.0))  # 5 m/s: the centrifugal force is 2 % of the creep's hold
    r = run_rigid(5.0, 3.0, setup=setup, curvature_per_m=-1.0 / R)  # curving to the left
    s = r.slots[-1].reshape(4, 4, -1)
    dr = s[:, 2, 5] - s[:, 0, 5]  # right (outer) minus left (inner) rolling radius (m)
    b0, r0 = setup.car.parameters.wheel_contact_half_distance_m, setup.tables.r_roll
    assert np.allclose(dr, 2 * b0 * r0 / R, rtol=0.03)
    assert np.all(r.q[-1, 15::4] > 0.003)  # shifted outwards, to the right
    assert np.abs(r.q[-1] - r.q[0]).max() < 1e-8


@pytest.mark.parametrize("speed_m_s", [5.0, 80 / 3.6])
def test_the_lateral_forces_on_a_curve_sum_to_the_centrifugal_force(speed_m_s):
    setup = full_setup(speed_m_s)
    r = run_rigid(speed_m_s, 3.0, setup=setup, curvature_per_m=-1.0 / R)
    mass = setup.car.total_weight_N() / setup.car.parameters.gravity_m_per_s2
    fy = r.slots[:, :, 1].sum(axis=1)  # on the wheels, vehicle frame (the curve's centre on the left, -y)
    assert fy[0] == pytest.approx(-mass * speed_m_s ** 2 / R, rel=0.01)
    assert fy[-1] == pytest.approx(-mass * speed_m_s ** 2 / R, rel=0.01)
    assert np.abs(r.q[-1] - r.q[0]).max() < 1e-8
    lead, trail = r.q[-1, 15], r.q[-1, 19]
    assert lead > trail > 0.0  # the leading wheelset of a bogie runs further out (its angle of attack)


def test_on_the_straight_the_curve_terms_vanish(cn18):
    assert route_curve_terms(None, None, cn18, "main", np.zeros((3, 8)), 70.0, 1e-4) is None
    setup = full_setup(70.0)
    ta, tb, tt = rigid_plain_schedule(1, setup.tables)
    q, _ = static_rigid(setup, ta[0], tb[0], tt[0])
    q[15], q[18] = 0.002, 1e-3
    qd = np.linspace(-0.01, 0.01, 31)
    out = []
    for rail in (np.zeros((16, 4)), np.zeros((16, 5))):
        Q, slots = np.zeros(31), np.zeros((16, 9))
        contact_forces(setup.system, q, qd, ta[0], tb[0], tt[0], rail, Q, slots)
        out.append((Q, slots))
    assert np.array_equal(out[0][0], out[1][0]) and np.array_equal(out[0][1], out[1][1])


@pytest.mark.slow
def test_cn18_diverging_at_its_permitted_speed_runs_end_to_end():
    r = run_full_case("cn18", "original", 80.0, route="diverging")
    for panel in ("switch", "closure", "crossing"):
        p = r.panels[panel]
        print(panel, {k: round(v, 3) for k, v in p.items()})
        assert 0.0 < p["derailment_coefficient_max"] < 0.8 and p["wheel_force_max_kN"] > 61.7
    w = r.wheels()
    on_curve = (r.x_lead > 30.0) & (r.x_lead < 40.0)  # every wheelset on the lead curve, in the closure panel
    lat = w["wheelset_lateral_m"][on_curve].mean(axis=0)
    steady = run_rigid(80 / 3.6, 0.01, curvature_per_m=-1.0 / R).q[0, 15::4]
    assert np.allclose(lat, steady, atol=1e-3)  # the quasi-static curving of a plain curve, within 1 mm
