"""Local metres <-> WGS84: pymap3d round trips, float degrees and through 1e-7 degree integers."""

from __future__ import annotations

import math

import numpy as np
import pymap3d
from hypothesis import given, settings
from hypothesis import strategies as st

from gcqap_mission.mission.geo import (
    deg_to_e7,
    e7_step_m,
    e7_to_deg,
    e7_to_local,
    geodetic_to_local,
    local_to_e7,
    local_to_geodetic,
)
from gcqap_mission.model.scenario import GeoOrigin

origins = st.builds(
    GeoOrigin,
    lat_deg=st.floats(-80.0, 80.0),
    lon_deg=st.floats(-180.0, 180.0),
    alt_m=st.floats(-400.0, 8000.0),
)
# anywhere in the largest area a scenario allows (100 km x 100 km)
coords = st.floats(0.0, 100_000.0)


@settings(max_examples=200, deadline=None)
@given(origin=origins, x=coords, y=coords)
def test_float_degree_round_trip_is_below_a_millimetre(
    origin: GeoOrigin, x: float, y: float
) -> None:
    lat, lon = local_to_geodetic(x, y, origin=origin)
    x2, y2 = geodetic_to_local(lat, lon, origin=origin)
    assert math.hypot(float(x2) - x, float(y2) - y) < 1e-3


@settings(max_examples=200, deadline=None)
@given(origin=origins, x=st.floats(0.0, 5000.0), y=st.floats(0.0, 5000.0))
def test_e7_round_trip_is_within_half_a_step_per_axis_and_below_a_centimetre(
    origin: GeoOrigin, x: float, y: float
) -> None:
    lat_e7, lon_e7 = local_to_e7(x, y, origin=origin)
    x2, y2 = e7_to_local(lat_e7, lon_e7, origin=origin)
    north_step_m, east_step_m = e7_step_m(origin=origin)
    # rounding moves the point by at most half a step on each axis (axes ~ east/north here)
    bound = 0.5 * math.hypot(north_step_m, east_step_m) * 1.001 + 1e-6
    err = math.hypot(float(x2) - x, float(y2) - y)
    assert err <= bound
    assert err < 0.01


def test_forward_is_the_enu_tangent_plane_and_not_flat_earth() -> None:
    origin = GeoOrigin()
    lat, lon = local_to_geodetic(np.array([1000.0]), np.array([500.0]), origin=origin)
    lat_ref, lon_ref, _h = pymap3d.enu2geodetic(
        1000.0, 500.0, 0.0, origin.lat_deg, origin.lon_deg, origin.alt_m
    )
    assert float(lat[0]) == float(lat_ref) and float(lon[0]) == float(lon_ref)
    # WGS84 meridian radius of curvature M at the origin (plus its height): 1 km north is
    # 1000 / (M + h) rad, 0.00899385 deg; a sphere of 6371 km would give 0.00899253 deg
    a, f = 6378137.0, 1 / 298.257223563
    e2 = f * (2 - f)
    phi = math.radians(origin.lat_deg)
    m = a * (1 - e2) / (1 - e2 * math.sin(phi) ** 2) ** 1.5
    lat_n, _ = local_to_geodetic(0.0, 1000.0, origin=origin)
    expected = math.degrees(1000.0 / (m + origin.alt_m))
    assert abs(float(lat_n) - origin.lat_deg - expected) < 2e-8  # 2 mm: M varies over 1 km


def test_e7_conversions_round_and_invert() -> None:
    assert deg_to_e7(47.3977421) == 473977421
    assert deg_to_e7(-8.54559449) == -85455945
    assert e7_to_deg(473977421) == 47.3977421
    values = np.array([0, 1, -1, 473977421, -1799999999, 899999999])
    assert np.array_equal(deg_to_e7(e7_to_deg(values)), values)
    assert e7_step_m(origin=GeoOrigin(lat_deg=0.0, lon_deg=0.0, alt_m=0.0))[0] < 0.0112
