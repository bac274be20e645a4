"""Flat-earth local <-> geodetic conversion against a WGS-84 geodesic (Vincenty) oracle."""

import math

import pytest

from uuv_autopilot.gnc.geo import WGS84_A_M, WGS84_F, GlobalOrigin, global_to_local, local_to_global

ORIGIN = GlobalOrigin(47.3977419, 8.5455938, 488.0)


def vincenty_distance_m(lat1, lon1, lat2, lon2):
    """Geodesic distance on WGS-84 (Vincenty's inverse formula), the test oracle."""
    a, f = WGS84_A_M, WGS84_F
    b = a * (1 - f)
    big_l = math.radians(lon2 - lon1)
    u1 = math.atan((1 - f) * math.tan(math.radians(lat1)))
    u2 = math.atan((1 - f) * math.tan(math.radians(lat2)))
    su1, cu1, su2, cu2 = math.sin(u1), math.cos(u1), math.sin(u2), math.cos(u2)
    lam = big_l
    for _ in range(200):
        sl, cl = math.sin(lam), math.cos(lam)
        ss = math.hypot(cu2 * sl, cu1 * su2 - su1 * cu2 * cl)
        cs = su1 * su2 + cu1 * cu2 * cl
        sig = math.atan2(ss, cs)
        sa = cu1 * cu2 * sl / ss
        c2a = 1 - sa * sa
        c2sm = cs - 2 * su1 * su2 / c2a
        c = f / 16 * c2a * (4 + f * (4 - 3 * c2a))
        prev = lam
        lam = big_l + (1 - c) * f * sa * (sig + c * ss * (c2sm + c * cs * (-1 + 2 * c2sm * c2sm)))
        if abs(lam - prev) < 1e-13:
            break
    u2sq = c2a * (a * a - b * b) / (b * b)
    big_a = 1 + u2sq / 16384 * (4096 + u2sq * (-768 + u2sq * (320 - 175 * u2sq)))
    big_b = u2sq / 1024 * (256 + u2sq * (-128 + u2sq * (74 - 47 * u2sq)))
    ds = big_b * ss * (c2sm + big_b / 4 * (cs * (-1 + 2 * c2sm * c2sm)
                                            - big_b / 6 * c2sm * (-3 + 4 * ss * ss) * (-3 + 4 * c2sm * c2sm)))
    return b * big_a * (sig - ds)


@pytest.mark.parametrize("x, y",
                         [(1000.0, 1000.0), (5000.0, -3000.0), (-2000.0, 2000.0), (0.0, 3000.0), (-4000.0, 0.0)])
def test_distance_from_origin_matches_the_geodesic_to_a_centimetre(x, y):
    lat, lon, _ = local_to_global(ORIGIN, x, y, 0.0)
    assert vincenty_distance_m(ORIGIN.lat_deg, ORIGIN.lon_deg, lat, lon) == pytest.approx(math.hypot(x, y), abs=0.01)


@pytest.mark.parametrize("origin", [ORIGIN, GlobalOrigin(-33.9, 151.2, 0.0), GlobalOrigin(0.0, 179.999, -5.0),
                                    GlobalOrigin(78.2, -15.6, 10.0)])
def test_local_to_global_and_back_is_exact(origin):
    for x, y, z in [(0.0, 0.0, 0.0), (1234.5, -987.6, 42.0), (-8000.0, 8000.0, 300.0)]:
        back = global_to_local(origin, *local_to_global(origin, x, y, z))
        assert back == pytest.approx((x, y, z), abs=1e-6)


def test_depth_is_minus_altitude_relative_to_the_origin():
    assert local_to_global(ORIGIN, 0.0, 0.0, 25.0)[2] == pytest.approx(ORIGIN.alt_m - 25.0)
    assert global_to_local(ORIGIN, ORIGIN.lat_deg, ORIGIN.lon_deg, 400.0)[2] == pytest.approx(88.0)


def test_longitude_wraps_across_the_antimeridian():
    origin = GlobalOrigin(0.0, 179.9999, 0.0)
    lat, lon, _ = local_to_global(origin, 0.0, 100.0, 0.0)
    assert -180.0 <= lon < -179.99
    assert global_to_local(origin, lat, lon, 0.0)[1] == pytest.approx(100.0, abs=1e-6)


@pytest.mark.parametrize("bad", [(91.0, 0.0, 0.0), (0.0, 181.0, 0.0), (math.nan, 0.0, 0.0), (0.0, 0.0, math.inf)])
def test_origin_refuses_impossible_coordinates(bad):
    with pytest.raises(ValueError):
        GlobalOrigin(*bad)
