"""The one-point geodesy and frame code equals the vectorised WGS-84 functions."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mavtrack import geodesy
from mavtrack.frames import LocalFrame

lat = st.floats(-89.9, 89.9)
lon = st.floats(-180.0, 180.0)
alt = st.floats(-500.0, 20_000.0)


@settings(max_examples=200)
@given(lat, lon, alt, lat, lon, alt)
def test_point_functions_equal_vector_functions(la, lo, al, la0, lo0, al0) -> None:
    np.testing.assert_allclose(
        geodesy.geodetic_to_ecef_point(la, lo, al), geodesy.geodetic_to_ecef(la, lo, al), rtol=1e-14
    )
    ecef = geodesy.geodetic_to_ecef(la, lo, al)
    g = geodesy.ecef_to_geodetic(ecef)
    gp = geodesy.ecef_to_geodetic_point(*ecef)
    np.testing.assert_allclose(gp[:2], [g.lat_deg, g.lon_deg], rtol=0, atol=1e-11)
    assert abs(gp[2] - float(g.alt_m)) < 1e-6
    np.testing.assert_allclose(
        geodesy.enu_rotation_point(la, lo), geodesy.enu_rotation(la, lo), rtol=0, atol=1e-15
    )
    frame = LocalFrame(la0, lo0, al0)
    enu = frame.to_enu(la, lo, al)
    np.testing.assert_allclose(enu, geodesy.geodetic_to_enu(la, lo, al, la0, lo0, al0), atol=1e-6)
    back = frame.to_geodetic(enu)
    assert abs(back[0] - la) < 1e-9
    assert abs((back[1] - lo + 180.0) % 360.0 - 180.0) < 1e-9  # -180 and 180 are one meridian
    assert abs(back[2] - al) < 1e-5


def test_rotations_are_orthonormal_and_consistent() -> None:
    frame = LocalFrame(-35.36, 149.16, 1000.0)
    c = frame.rotation_to_local(-36.0, 150.5)
    np.testing.assert_allclose(c @ c.T, np.eye(3), atol=1e-15)
    full = geodesy.enu_rotation(-36.0, 150.5) @ geodesy.enu_rotation(-35.36, 149.16).T
    np.testing.assert_allclose(c, full, atol=1e-15)
    v = frame.velocity_from_local_ned(-35.36, 149.16, np.array([10.0, 20.0, -3.0]))
    np.testing.assert_allclose(v, [20.0, 10.0, 3.0], atol=1e-12)  # at the origin: N,E,D -> E,N,U
