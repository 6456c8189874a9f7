"""LocalFrame: WGS84 latitude/longitude ↔ local x east / y north metres (offset_tracking.geo)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pyproj import Geod, Proj

from offset_tracking.geometry.geo import LocalFrame, utm_epsg

GEOD = Geod(ellps="WGS84")


@pytest.mark.parametrize("kind", ["enu", "utm"])
@pytest.mark.parametrize("lat, lon", [(0.5, 10.0), (60.0, 10.7), (-33.9, 18.4), (45.0, 5.99)])
def test_round_trip_local_geographic_local_below_a_millimetre(kind, lat, lon):
    frame = LocalFrame.around(lat, lon, kind)
    rng = np.random.default_rng(1)
    x, y = rng.uniform(-3000, 3000, 200), rng.uniform(-3000, 3000, 200)
    back_x, back_y = frame.to_local(*frame.to_geographic(x, y))
    assert np.max(np.hypot(back_x - x, back_y - y)) < 1e-3


@settings(max_examples=40, deadline=None)
@given(lat0=st.floats(-79.0, 83.0), lon0=st.floats(-179.0, 179.0), kind=st.sampled_from(["enu", "utm"]),
       azimuth=st.floats(0.0, 360.0), distance=st.floats(0.0, 10_000.0))
def test_geographic_round_trip_to_a_nanodegree(lat0, lon0, kind, azimuth, distance):
    lon, lat, _ = GEOD.fwd(lon0, lat0, azimuth, distance)
    frame = LocalFrame.around(lat0, lon0, kind)
    lat2, lon2 = frame.to_geographic(*frame.to_local(lat, lon))
    assert abs(lat2 - lat) < 1e-9 and abs(lon2 - lon) < 1e-9


@pytest.mark.parametrize("lat", [0.2, 60.0])
def test_enu_distances_and_directions_are_true(lat):
    """A point 1 km away along azimuth A (geodesic) lands 1 km away along heading 90° − A."""
    frame = LocalFrame.around(lat, 10.0)
    assert frame.to_local(lat, 10.0) == pytest.approx((0.0, 0.0), abs=1e-9)
    for azimuth in (0.0, 45.0, 90.0, 200.0):
        lon, lat2, _ = GEOD.fwd(10.0, lat, azimuth, 1000.0)
        x, y = frame.to_local(lat2, lon)
        assert math.hypot(x, y) == pytest.approx(1000.0, abs=1e-3)  # < 1 ppm
        error = (math.degrees(math.atan2(y, x)) - (90.0 - azimuth) + 180.0) % 360.0 - 180.0
        assert abs(error) < 1e-4


def test_utm_frame_stays_in_the_origin_zone_across_the_border():
    frame = LocalFrame.around(45.0, 5.99, "utm")
    assert frame.crs == "EPSG:32631" and utm_epsg(45.0, 6.01) == 32632
    x, y = frame.to_local(45.0, 6.02)  # 2.4 km east, in zone 32: still zone 31's grid
    scale = Proj(frame.crs).get_factors(6.005, 45.0).meridional_scale  # zone 31's scale there, 1.0003
    assert math.hypot(x, y) == pytest.approx(GEOD.inv(5.99, 45.0, 6.02, 45.0)[2] * scale, rel=1e-6)
    # the grid is rotated by zone 31's convergence (2.1° at its edge), not zone 32's (−2.1°)
    assert math.degrees(math.atan2(y, x)) == pytest.approx(frame.convergence(45.0, 6.005), abs=0.01)


def test_utm_zone_exceptions_and_hemispheres():
    assert utm_epsg(60.0, 5.0) == 32632  # Norway 32V
    assert utm_epsg(78.0, 15.0) == 32633  # Svalbard
    assert utm_epsg(-33.9, 18.4) == 32734
    assert utm_epsg(10.0, 180.0) == 32660
    with pytest.raises(ValueError, match="UTM covers"):
        LocalFrame.around(85.0, 0.0, "utm")


def test_heading_conversion_accounts_for_grid_convergence():
    """A true azimuth measured by a GNSS compass (HDT) → heading CCW from +x of the local grid."""
    for frame in (LocalFrame.around(60.0, 11.9, "utm"), LocalFrame.around(60.0, 11.9, "enu")):
        for lat, lon in ((60.0, 11.9), (60.05, 12.0)):
            lon2, lat2, _ = GEOD.fwd(lon, lat, 30.0, 10.0)
            (x1, x2), (y1, y2) = frame.to_local(np.array([lat, lat2]), np.array([lon, lon2]))
            expected = math.atan2(y2 - y1, x2 - x1)
            assert frame.heading_to_local(30.0, lat, lon) == pytest.approx(expected, abs=2e-6)
    utm = LocalFrame.around(60.0, 11.9, "utm")
    assert utm.convergence(60.0, 11.9) == pytest.approx(2.51, abs=0.01)  # ≈ (11.9 − 9)° · sin 60°
    assert LocalFrame.around(60.0, 11.9).convergence(60.0, 11.9) == pytest.approx(0.0, abs=1e-9)


def test_dict_round_trip_and_validation():
    frame = LocalFrame.around(60.0, 10.0, "utm")
    assert LocalFrame.from_dict(frame.to_dict()) == frame
    with pytest.raises(ValueError, match="missing"):
        LocalFrame.from_dict({"crs": "EPSG:32632"})
    with pytest.raises(ValueError, match="projected"):
        LocalFrame("EPSG:4326")
    with pytest.raises(ValueError, match="not a valid CRS"):
        LocalFrame("nonsense")
    with pytest.raises(ValueError, match="latitude must be finite and within"):
        frame.to_local([60.0, 91.0], [10.0, 10.0])
    with pytest.raises(ValueError, match="longitude .* at index 0"):
        frame.to_local(60.0, math.nan)
    with pytest.raises(ValueError, match="kind"):
        LocalFrame.around(60.0, 10.0, "ecef")
    with pytest.raises(ValueError, match="finite"):
        frame.to_geographic(math.inf, 0.0)


def test_documented_enu_scale_errors_are_pyprojs():
    """The ENU (transverse Mercator) scale error quoted in geo's docstring and docs/real-data.md, at
    1, 5 and 10 km east of the origin, is pyproj's (measured: 0.0122–0.0124 ppm at 1 km, 0.306–0.309
    ppm at 5 km, 1.225–1.237 ppm at 10 km, from 60° N to the equator) to the digits shown."""
    import re
    from pathlib import Path

    from offset_tracking.geometry import geo

    docs = (Path(__file__).resolve().parents[1] / "docs" / "real-data.md").read_text(encoding="utf-8")
    path_files = docs.split("## Path files", 1)[1].split("\n## ", 1)[0]
    for text in (geo.__doc__, path_files):
        quoted = dict((int(km), ppm) for ppm, km in re.findall(r"(\d+\.\d+) ppm at (\d+) km", text))
        assert sorted(quoted) == [1, 5, 10], quoted
        for lat in (0.0, 45.0, 60.0):
            frame = LocalFrame.around(lat, 10.0)
            for km, ppm in quoted.items():
                lon, lat2, _ = GEOD.fwd(10.0, lat, 90.0, 1000.0 * km)
                scale = Proj(frame.crs).get_factors(lon, lat2).meridional_scale
                decimals = len(ppm.split(".")[1])
                assert abs((scale - 1.0) * 1e6 - float(ppm)) <= 0.5 * 10.0**-decimals, (lat, km, ppm)


def test_first_bad_geographic_is_the_first_bad_position():
    from offset_tracking.geometry.geo import first_bad_geographic

    assert first_bad_geographic([10.0, 20.0], [0.0, 180.0]) is None
    bad = first_bad_geographic([10.0, 20.0, math.nan], [0.0, 200.0, 0.0])
    assert (bad.index, bad.label, bad.count, bad.reason) == (1, "longitude", 2, "longitude 200.0 outside ±180°")
    assert first_bad_geographic([math.nan], [math.inf]).reason == "latitude nan is not finite"
