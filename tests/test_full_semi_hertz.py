"""The semi-Hertzian normal contact in the full model's loop (ContactParameters(normal="semi_hertz"):
full_contact.normal_tables precomputes each table entry's Kik-Piotrowski law N = N_ref (delta / delta_ref)^n,
padopt.dynamics.semi_hertz, at the penetration where Hertz carries the static wheel load).

References and tolerances:
- Hertzian geometry (a cylinder on a R300 crown, B/A = 1.43): the loop's semi-Hertz force over Hertz's at
  the same penetration lies in (1.03, 1.06), the band tests/test_semi_hertz.py establishes for B/A = 1.43
  (the method's +4.8 %), at 0.5, 1 and 2 times the reference penetration;
- LMA on CN60: at the reference penetration of a table node the loop's force is semi_hertz_contact's to
  1e-9; at 0.6 and 1.5 times it the power law stays within 1.5 % of the direct evaluation (measured 1.04 %);
- plain track, rigid, semi-Hertz: every static wheel load W/8 to 1e-6 (measured 1.5e-12).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from padopt.dynamics import contact_geometry as cg
from padopt.dynamics import semi_hertz as sh
from padopt.dynamics.full_contact import (
    OUT_N,
    Q_GAP,
    Q_SH_DELTA,
    ContactParameters,
    build_table_set,
    contact_prm,
    default_wheelset,
    hertz_ratio_table,
    normal_tables,
    wheelset_forces,
)
from padopt.dynamics.full_model import full_setup, rigid_plain_schedule, static_rigid
from padopt.dynamics.profiles import profile_from_points

W8 = 61648.46
SEMI = ContactParameters(normal="semi_hertz")


def _right_force(tables, normal, y, penetration_m):
    """The right wheel's normal force (N) of the loop kernel at lateral shift y (m), roll 0, lowered by
    penetration_m (m) below the contact (the left wheel off its rail)."""
    cp = ContactParameters(normal=normal)
    data = tables.data
    j = round((y - tables.grid[0]) / tables.grid[1])
    gap = data[tables.plain[0], Q_GAP, j, data.shape[3] // 2]
    st = np.array([y, gap + penetration_m, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    ta = np.array([-1, -1, tables.plain[0], -1], np.int64)
    gen, out = np.zeros(4), np.zeros((4, 9))
    wheelset_forces(data, tables.grid, hertz_ratio_table(), contact_prm(70.0, tables.r_roll, cp), st, ta, ta,
                    np.zeros(4), np.zeros((4, 4)), gen, out)
    return out[2, OUT_N], gap


def _delta_ref(tables, y):
    j = round((y - tables.grid[0]) / tables.grid[1])
    return tables.data[tables.plain[0], Q_SH_DELTA, j, tables.data.shape[3] // 2]


@pytest.fixture(scope="module")
def hertzian():
    y = np.linspace(-0.06, 0.06, 241)
    cylinder = cg.Wheelset(profile_from_points(y, 0.0 * y, name="cylinder", kind="wheel", frame="wheel"))
    yr = np.linspace(-0.03, 0.03, 241)
    crown = profile_from_points(0.029 + yr, -(0.3 - np.sqrt(0.3 ** 2 - yr ** 2)), name="R300", kind="rail",
                                frame="track")
    return normal_tables(build_table_set(cylinder, rail=crown), SEMI, W8)


@pytest.mark.parametrize("factor", [0.5, 1.0, 2.0])
def test_semi_hertz_in_the_loop_is_hertz_plus_the_methods_five_percent_on_hertzian_geometry(hertzian, factor):
    d = factor * _delta_ref(hertzian, 0.0)
    semi, _ = _right_force(hertzian, "semi_hertz", 0.0, d)
    hertz, _ = _right_force(hertzian, "hertz", 0.0, d)
    print(f"cylinder on R300, {d * 1e6:.1f} um: semi-Hertz / Hertz = {semi / hertz:.4f}")
    assert 1.03 < semi / hertz < 1.06


@pytest.fixture(scope="module")
def lma():
    return normal_tables(build_table_set(), SEMI, W8)


@pytest.mark.parametrize("y", [0.0, 0.002, 0.004, 0.008])
def test_the_loops_semi_hertz_law_follows_the_direct_method_on_lma_cn60(lma, y):
    ws, rail = default_wheelset(), cg.plain_track().right
    d_ref = _delta_ref(lma, y)
    for factor, tol in ((1.0, 1e-9), (0.6, 0.015), (1.5, 0.015)):
        loop, gap = _right_force(lma, "semi_hertz", y, factor * d_ref)
        direct = sh.total_normal_force(sh.semi_hertz_contact(ws, rail, cg.RIGHT, y, 0.0, gap + factor * d_ref))
        print(f"y {y * 1e3:.0f} mm, {factor} delta_ref: loop {loop:.1f} N, direct {direct:.1f} N")
        assert loop == pytest.approx(direct, rel=tol)


def test_plain_track_static_wheel_loads_are_w_over_8_with_semi_hertz():
    st = full_setup(250 / 3.6, 1e-4, contact=SEMI)
    ta, tb, tt = rigid_plain_schedule(1, st.tables)
    _, out = static_rigid(st, ta[0], tb[0], tt[0])
    w8 = st.car.total_weight_N() / 8.0
    assert np.abs(out[0::2, 0] / w8 - 1.0).max() < 1e-6
    assert np.all(out[1::2, 0] == 0.0)
    assert math.isclose(st.system.prm[5], 1.0)


def test_an_unknown_normal_law_is_refused():
    with pytest.raises(ValueError, match="normal"):
        ContactParameters(normal="kalker")
