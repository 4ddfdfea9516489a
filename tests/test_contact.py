"""Tests of the wheel-rail normal contact (padopt.dynamics.contact)."""

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from padopt.dynamics.contact import (
    InputError,
    effective_modulus,
    empirical_hertz_constant_cn,
    hertz_approach,
    hertz_constant,
    hertz_ellipse,
    hertz_force,
    hertz_force_and_stiffness,
    hertz_stiffness,
    load_rail_geometry,
    static_load_sharing,
)

E, NU = 2.06e11, 0.3
WHEEL_LOAD = 61.66e3       # N, static CRH2 wheel load of the vehicle model (docs/vehicle.md)


# ---------------------------------------------------------------------- Hertz constant

def test_circular_contact_closed_form():
    # Equal relative curvatures: wheel R in rolling direction, cone laterally, crown R.
    for R in (0.3, 0.43, 1.0):
        C = hertz_constant(R, math.inf, R, E, NU)
        closed = 4.0 / 3.0 * effective_modulus(E, NU) * math.sqrt(R)
        assert C == pytest.approx(closed, rel=1e-6)


def _independent_hertz_constant(A, B, E_, nu):
    """Hertz constant with elliptic integrals by quadrature and a separate root solve."""
    Es = E_ / (2.0 * (1.0 - nu**2))
    A_s, B_l = min(A, B), max(A, B)

    def KE(m):
        K = quad(lambda t: 1.0 / math.sqrt(1.0 - m * math.sin(t) ** 2), 0, math.pi / 2,
                 epsabs=0, epsrel=1e-11, limit=200)[0]
        Ee = quad(lambda t: math.sqrt(1.0 - m * math.sin(t) ** 2), 0, math.pi / 2,
                  epsabs=0, epsrel=1e-11, limit=200)[0]
        return K, Ee

    def resid(m):
        K, Ee = KE(m)
        return (Ee / (1.0 - m) - K) / (K - Ee) - B_l / A_s

    m = brentq(resid, 1e-6, 1 - 1e-9, xtol=1e-15)
    K, Ee = KE(m)
    # gap A x^2 + B y^2, p0 b/E*: A_s = p0 b (K-E)/(E* m a^2), delta = p0 b K / E*
    # write with P = 2/3 pi a b p0 and b = a sqrt(1-m) and eliminate a:
    P = 1.0
    a = (3.0 * P * (K - Ee) / (2.0 * math.pi * Es * m * A_s)) ** (1.0 / 3.0)
    delta = 3.0 * P * K / (2.0 * math.pi * Es * a)
    return P / delta**1.5, m


def test_elliptic_contact_against_independent_computation():
    A, B = 0.5 / 0.43, 0.5 / 0.300
    C_ref, m_ref = _independent_hertz_constant(A, B, E, NU)
    ell = hertz_ellipse(A, B, E, NU)
    assert ell.m == pytest.approx(m_ref, rel=1e-8)
    assert ell.C_H == pytest.approx(C_ref, rel=1e-8)
    assert hertz_constant(0.43, math.inf, 0.300, E, NU) == pytest.approx(C_ref, rel=1e-8)
    # ellipse semi-major axis lies along the smaller curvature (rolling direction here)
    assert ell.axis_ratio < 1.0
    # order of magnitude of the semi-axes for 70 kN: a few mm
    a = ell.a_coef * WHEEL_LOAD ** (1 / 3)
    b = ell.b_coef * WHEEL_LOAD ** (1 / 3)
    assert 4e-3 < a < 8e-3 and 3e-3 < b < a


def test_hertz_constant_symmetric_in_curvature_order():
    # rotating the ellipse by 90 deg (swap curvatures) does not change C_H
    c1 = hertz_ellipse(1.0, 3.0, E, NU).C_H
    c2 = hertz_ellipse(3.0, 1.0, E, NU).C_H
    assert c1 == pytest.approx(c2, rel=1e-12)


def test_hertz_constant_against_chinese_empirical_formula():
    # P = (delta/G)^1.5, G = 4.57 R^-0.149 x 1e-8 m/N^(2/3) (conical tread), R = 0.43 m.
    C_H = hertz_constant(0.43, math.inf, 0.300, E, NU)
    C_cn = empirical_hertz_constant_cn(0.43, "conical")
    rel = C_H / C_cn - 1.0
    # docs/contact.md: Hertz is ~7 % stiffer; accept up to 15 %
    assert 0.0 < rel < 0.15
    assert rel == pytest.approx(0.0699, abs=0.002)
    # the data file reproduces the same constant
    assert load_rail_geometry().hertz_constant() == pytest.approx(C_H, rel=1e-12)


def test_hertz_constant_rejects_conformal_and_bad_input():
    with pytest.raises(ValueError):
        hertz_constant(0.43, -0.25, 0.30)        # concave tread more curved than crown
    with pytest.raises(ValueError):
        hertz_constant(-0.43, math.inf, 0.30)
    with pytest.raises(ValueError):
        hertz_constant(0.43, 0.0, 0.30)
    # a concave tread (worn profile) softens the curvature sum -> larger C_H
    assert hertz_constant(0.43, -0.5, 0.30) > hertz_constant(0.43, math.inf, 0.30)


# ---------------------------------------------------------------------- force law

def test_force_compression_only_and_vectorised():
    C = 9e10
    d = np.array([-1e-4, 0.0, 1e-5, 1e-4])
    P = hertz_force(d, C)
    assert P.shape == d.shape
    assert P[0] == 0.0 and P[1] == 0.0
    assert P[3] == pytest.approx(C * 1e-4**1.5)
    assert hertz_force(-2e-5, C) == 0.0
    assert isinstance(hertz_force(1e-5, C), float)
    k = hertz_stiffness(d, C)
    assert k[0] == 0.0 and k[1] == 0.0
    # derivative against a central difference
    x, h = 8e-5, 1e-9
    fd = (hertz_force(x + h, C) - hertz_force(x - h, C)) / (2 * h)
    assert hertz_stiffness(x, C) == pytest.approx(fd, rel=1e-6)
    P2, k2 = hertz_force_and_stiffness(d, C)
    np.testing.assert_array_equal(P2, P)
    np.testing.assert_array_equal(k2, k)
    assert np.all(np.diff(hertz_force(np.linspace(-1e-4, 2e-4, 50), C)) >= 0.0)


def test_hertz_approach_is_the_inverse_of_the_force():
    # delta = (P / C_H)^(2/3) gives back P = C_H delta^1.5 (round-off, 1e-14), from 1 N to 200 kN.
    C = 9.069e10
    for P in (1.0, 61.66e3, 2e5):
        assert hertz_force(hertz_approach(P, C), C) == pytest.approx(P, rel=1e-14)


# ---------------------------------------------------------------------- load sharing

@pytest.mark.parametrize("h1,h2", [(0.0, 0.0), (0.0, 2e-5), (0.0, 6e-5), (3e-5, 0.0),
                                   (0.0, 5e-4), (-4e-5, 1e-5)])
def test_static_load_sharing_two_rigid_rails(h1, h2):
    C = hertz_constant(0.43, math.inf, 0.300)
    z, f = static_load_sharing(WHEEL_LOAD, [h1, h2], C)

    def resid(zz):
        return (C * max(zz - h1, 0.0) ** 1.5 + C * max(zz - h2, 0.0) ** 1.5 - WHEEL_LOAD)

    lo = min(h1, h2)
    z_ref = brentq(resid, lo, lo + 1e-2, xtol=1e-16, rtol=1e-15)
    assert z == pytest.approx(z_ref, rel=1e-10, abs=1e-16)
    assert f.sum() == pytest.approx(WHEEL_LOAD, rel=1e-10)
    assert np.all(f >= 0.0)
    if h1 < h2:
        assert f[1] < f[0]
    elif h2 < h1:
        assert f[0] < f[1]
    else:
        assert f[0] == pytest.approx(f[1], rel=1e-12)
    delta0 = (WHEEL_LOAD / C) ** (2 / 3)
    if abs(h1 - h2) >= delta0:
        assert min(f) == 0.0            # gap larger than the single-rail approach


def test_static_load_sharing_absent_rail():
    C = 9e10
    z, f = static_load_sharing(WHEEL_LOAD, [0.0, np.inf], C)
    assert f[1] == 0.0 and f[0] == pytest.approx(WHEEL_LOAD)
    assert z == pytest.approx((WHEEL_LOAD / C) ** (2 / 3))


# ---------------------------------------------------------------------- rail geometry

@pytest.fixture(scope="module")
def geo():
    return load_rail_geometry()


def test_table_nodes_return_table_values(geo):
    for pair in (geo.switch, geo.crossing):
        np.testing.assert_array_equal(pair.top_width(pair.s_m), pair.top_width_mm)
        np.testing.assert_array_equal(pair.lowering(pair.s_m), pair.lowering_mm)
        y_main, y_second = pair.contact_y(pair.s_m)
        np.testing.assert_allclose(y_second, pair.gauge_line_y_mm + pair.contact_offset_mm)
        np.testing.assert_allclose(
            y_main, pair.reference_contact_y_mm + pair.main_rail_shift_factor * pair.top_width_mm)
        # midpoint of a finite interval: linear interpolation
        k = int(np.argmax(np.isfinite(pair.lowering_mm)))
        s_mid = 0.5 * (pair.s_m[k] + pair.s_m[k + 1])
        assert pair.lowering(s_mid) == pytest.approx(
            0.5 * (pair.lowering_mm[k] + pair.lowering_mm[k + 1]))


def test_offsets_formula_and_outside_table(geo):
    sw = geo.switch
    s = np.array([-1.0, 0.0, 3.852, 20.0])
    h_main, h_second = sw.offsets(s)
    assert h_main.shape == s.shape and h_second.shape == s.shape
    # before the tip: second rail absent, main rail at reference
    assert np.isinf(h_second[0]) and h_main[0] == 0.0
    assert np.isinf(h_second[1]) and h_main[1] == 0.0
    # at a node: the documented formula, in metres
    y_ref = sw.reference_contact_y_mm
    dr = sw.tread_drop
    k = 5
    assert sw.s_m[k] == 3.852
    y_sec = sw.gauge_line_y_mm + sw.contact_offset_mm[k]
    y_main = y_ref + sw.top_width_mm[k]
    assert h_second[2] == pytest.approx((sw.lowering_mm[k] - (dr(y_sec) - dr(y_ref))) * 1e-3)
    assert h_main[2] == pytest.approx((dr(y_ref) - dr(y_main)) * 1e-3)
    # gauge-side contact: larger radius there brings the switch rail into contact earlier
    assert h_second[2] < sw.lowering_mm[k] * 1e-3
    # far behind: switch rail flush, stock rail moved away out of contact
    assert h_second[3] == pytest.approx(0.0, abs=2e-5)
    assert h_main[3] > 5e-3
    # scalar input -> 0-d arrays
    hm, hs = sw.offsets(3.852)
    assert np.ndim(hm) == 0 and float(hs) == pytest.approx(h_second[2])


def test_brief_literal_model_recovered_with_zero_shift(geo):
    from dataclasses import replace
    sw0 = replace(geo.switch, main_rail_shift_factor=0.0)
    h_main, _ = sw0.offsets(np.linspace(0.0, 12.0, 50))
    np.testing.assert_array_equal(h_main, 0.0)


def _transfer_bounds_from_table(pair, delta0):
    """Node interval in which the two-rail zone must lie according to the tables."""
    h_main, h_second = pair.offsets(pair.s_m)
    diff = h_second - h_main
    before = np.nonzero(diff > delta0)[0]          # second rail clearly not touching
    after = np.nonzero(diff < -delta0)[0]          # main rail clearly not touching
    return pair.s_m[before.max()], pair.s_m[after.min()]


@pytest.mark.parametrize("which, w_lo, w_hi", [("switch", 25.0, 35.0), ("crossing", 30.0, 40.0)])
def test_transfer_region_lies_where_tables_say(geo, which, w_lo, w_hi):
    pair = geo[which]
    C = geo.hertz_constant()
    delta0 = (WHEEL_LOAD / C) ** (2 / 3)
    s = np.linspace(pair.s_m[0] - 0.5, pair.s_m[-1] + 2.0, 4001)
    Pm, Ps = pair.static_load_shares(s, WHEEL_LOAD, C)
    np.testing.assert_allclose(Pm + Ps, WHEEL_LOAD, rtol=1e-9)
    both = (Pm > 0.0) & (Ps > 0.0)
    assert np.any(both)
    s_lo, s_hi = _transfer_bounds_from_table(pair, delta0)
    assert s[both].min() >= s_lo and s[both].max() <= s_hi
    # in top-width terms (data: switch 25-35 mm, point rail 30-40 mm)
    assert pair.top_width(s[both].min()) >= w_lo and pair.top_width(s[both].max()) <= w_hi
    # ahead: main rail only; behind: second rail only
    assert np.all(Ps[s < s_lo] == 0.0) and np.all(Pm[s > s_hi] == 0.0)


def test_normal_forces_consistent_with_offsets(geo):
    sw = geo.switch
    C = geo.hertz_constant()
    s = np.array([1.0, 5.6, 9.0])
    z_w = np.array([1e-4, 1.2e-3, 2e-4])
    Pm, Ps, _km, ks = sw.normal_forces(s, z_w, 0.0, 0.0, C)
    hm, hs = sw.offsets(s)
    np.testing.assert_allclose(Pm, hertz_force(z_w - hm, C))
    np.testing.assert_allclose(Ps, hertz_force(z_w - hs, C))
    np.testing.assert_allclose(ks, hertz_stiffness(z_w - hs, C))
    s_absent = np.array([-0.5])
    _, Ps0, _, ks0 = sw.normal_forces(s_absent, np.array([5e-3]), 0.0, 0.0, C)
    assert Ps0[0] == 0.0 and ks0[0] == 0.0


# ---------------------------------------------------------------------- validation

_GOOD = """
[tread]
wheel_radius_m = 0.43
wheel_transverse_radius_m = inf
rail_crown_radius_m = 0.3
gauge_line_y_mm = -29.0
reference_contact_y_mm = 6.0
y_mm = [-30.0, 0.0, 30.0]
radius_change_mm = [1.0, 0.0, -0.75]

[switch]
main_rail_shift_factor = 1.0
s_m = [0.0, 1.0, 2.0]
top_width_mm = [0.0, 20.0, 50.0]
lowering_mm = [inf, 2.0, 0.0]

[crossing]
s_m = [0.0, 1.0]
top_width_mm = [10.0, 40.0]
lowering_mm = [5.0, 0.0]
"""


def _write(tmp_path, text, name="geo.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_load_from_path_and_default_offsets(tmp_path):
    g = load_rail_geometry(_write(tmp_path, _GOOD))
    np.testing.assert_allclose(g.crossing.contact_offset_mm, [5.0, 20.0])  # centre of width
    assert g.crossing.main_rail_shift_factor == 0.0


@pytest.mark.parametrize("old,new,key", [
    ("s_m = [0.0, 1.0, 2.0]", "s_m = [0.0, 2.0, 1.0]", "switch.s_m"),
    ("top_width_mm = [0.0, 20.0, 50.0]", "top_width_mm = [0.0, -20.0, 50.0]",
     "switch.top_width_mm"),
    ("lowering_mm = [inf, 2.0, 0.0]", "lowering_mm = [inf, 2.0]", "switch.lowering_mm"),
    ("lowering_mm = [inf, 2.0, 0.0]", "lowering_mm = [inf, nan, 0.0]", "switch.lowering_mm"),
    ("top_width_mm = [10.0, 40.0]", "top_width_mm = [10.0]", "crossing.top_width_mm"),
    ("y_mm = [-30.0, 0.0, 30.0]", "y_mm = [-30.0, 30.0, 0.0]", "tread.y_mm"),
    ("rail_crown_radius_m = 0.3", "rail_crown_radius_m = -0.3", "tread.rail_crown_radius_m"),
    ("gauge_line_y_mm = -29.0\n", "", "tread.gauge_line_y_mm"),
])
def test_validation_errors_name_file_and_key(tmp_path, old, new, key):
    assert old in _GOOD
    p = _write(tmp_path, _GOOD.replace(old, new))
    with pytest.raises(InputError) as exc:
        load_rail_geometry(p)
    assert str(p) in str(exc.value) and key in str(exc.value)


def test_missing_table_and_missing_file(tmp_path):
    p = _write(tmp_path, _GOOD.split("[crossing]")[0])
    with pytest.raises(InputError, match=r"\[crossing\]"):
        load_rail_geometry(p)
    with pytest.raises(InputError, match="not found"):
        load_rail_geometry(tmp_path / "nope.toml")
    with pytest.raises(InputError):
        load_rail_geometry("no_such_data_set")
    assert issubclass(InputError, ValueError)
