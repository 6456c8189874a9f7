"""Path files (offset_tracking.path_io) and the curvature of paths fitted to noisy recordings."""

import json
import math
import re
import warnings

import numpy as np
import pynmea2
import pytest
from pyproj import Geod, Proj

from offset_tracking.geometry import path as path_module
from offset_tracking.geometry.geo import LocalFrame
from offset_tracking.geometry import Path, arc, straight
from offset_tracking.io.paths import (
    PathDataError,
    PathDataWarning,
    PathFormatError,
    clean_points,
    load_path,
    save_path_csv,
    save_path_geojson,
)

GEOD = Geod(ellps="WGS84")
R = 15.0
STRAIGHT = 100.0
LENGTH = STRAIGHT + R * math.pi / 2


def geodesic_straight_and_arc(lat0, lon0, azimuth=60.0, step=0.1):
    """Lat/lon every `step` m of a 100 m geodesic then a 90° left turn on a geodesic circle R = 15 m."""
    d = np.arange(0.0, STRAIGHT + 1e-9, step)
    lon, lat, _ = GEOD.fwd(np.full_like(d, lon0), np.full_like(d, lat0), np.full_like(d, azimuth), d)
    _, back, _ = GEOD.inv(lon0, lat0, lon[-1], lat[-1])
    forward = back + 180.0  # the azimuth of travel at the end of the straight
    clon, clat, _ = GEOD.fwd(lon[-1], lat[-1], forward - 90.0, R)  # the centre, on the left
    az_cb, _, _ = GEOD.inv(clon, clat, lon[-1], lat[-1])
    theta = np.linspace(0.0, math.pi / 2, math.ceil(R * math.pi / 2 / step) + 1)[1:]
    alon, alat, _ = GEOD.fwd(np.full_like(theta, clon), np.full_like(theta, clat), az_cb - np.degrees(theta),
                             np.full_like(theta, R))
    return np.concatenate([lat, alat]), np.concatenate([lon, alon])


def check_straight_and_arc(path, straight_max=0.01):
    assert path.length == pytest.approx(LENGTH, rel=5e-4)
    s = np.linspace(STRAIGHT + 2.0, path.length - 2.0, 100)
    radius = 1.0 / np.mean(path.curvature_array(s))
    assert radius == pytest.approx(R, rel=0.01)
    assert np.max(np.abs(path.curvature_array(np.linspace(2.0, STRAIGHT - 3.0, 200)))) < straight_max
    return radius


def write_csv(file, header, rows, delimiter=","):
    lines = ["# generated", delimiter.join(header)] + [delimiter.join(f"{v:.10f}" for v in row) for row in rows]
    file.write_text("\n".join(lines) + "\n")


# --------------------------------------------------------------------------------------------
# Geographic input
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("lat0, lon0", [(0.3, 9.0), (60.0, 10.7)])
@pytest.mark.parametrize("delimiter", [",", ";", "\t"])
def test_latlon_csv_gives_true_lengths_and_radii(tmp_path, lat0, lon0, delimiter):
    lat, lon = geodesic_straight_and_arc(lat0, lon0)
    alt = np.full_like(lat, 101.5)
    file = tmp_path / "track.csv"
    write_csv(file, ["latitude", "longitude", "alt"], np.column_stack([lat, lon, alt]), delimiter)
    loaded = load_path(file)
    assert loaded.format == "csv" and loaded.frame is not None and loaded.warnings == []
    check_straight_and_arc(loaded.path)
    assert loaded.points[0] == pytest.approx([0.0, 0.0], abs=1e-9)  # the frame is centred on the first point
    assert np.all(loaded.altitude == 101.5)
    assert loaded.path.heading(1.0) == pytest.approx(math.radians(90.0 - 60.0), abs=1e-3)


def test_noisy_latlon_recording_at_60_north(tmp_path):
    lat, lon = geodesic_straight_and_arc(60.0, 10.7)
    frame = LocalFrame.around(60.0, 10.7)
    x, y = frame.to_local(lat, lon)
    rng = np.random.default_rng(7)
    lat_n, lon_n = frame.to_geographic(x + rng.normal(0, 0.015, x.shape), y + rng.normal(0, 0.015, y.shape))
    file = tmp_path / "noisy.csv"
    write_csv(file, ["lat", "lon"], np.column_stack([lat_n, lon_n]))
    loaded = load_path(file, frame=frame)
    assert loaded.frame is frame
    check_straight_and_arc(loaded.path, straight_max=0.015)


def test_a_path_across_a_utm_zone_border_stays_in_the_origin_zone(tmp_path):
    lat0, lon0 = 45.0, 5.995  # zone 31; the path goes 800 m east-north-east into zone 32 (6° E)
    d = np.arange(0.0, 800.0 + 1e-9, 0.2)
    lon, lat, _ = GEOD.fwd(np.full_like(d, lon0), np.full_like(d, lat0), np.full_like(d, 80.0), d)
    assert lon[0] < 6.0 < lon[-1]
    file = tmp_path / "border.csv"
    write_csv(file, ["lat", "lon"], np.column_stack([lat, lon]))
    loaded = load_path(file, frame_kind="utm")
    assert loaded.frame.crs == "EPSG:32631"
    scale = Proj("EPSG:32631").get_factors(6.0, 45.0).meridional_scale  # UTM's scale there (≈ 1.0003)
    assert loaded.path.length == pytest.approx(800.0 * scale, rel=2e-5)
    s = np.linspace(1.0, loaded.path.length - 1.0, 400)
    assert np.max(np.abs(loaded.path.curvature_array(s))) < 2e-4  # straight: R > 5 km
    x, y = loaded.points.T
    chord = np.array([x[-1], y[-1]]) / math.hypot(x[-1], y[-1])
    assert np.max(np.abs(x * chord[1] - y * chord[0])) < 0.005  # within 5 mm of the chord over 800 m
    enu = load_path(file)  # the same path in the ENU frame: true ground length
    assert enu.path.length == pytest.approx(800.0, rel=2e-5)


def test_geojson_linestring_feature_and_collection_and_round_trip(tmp_path):
    lat, lon = geodesic_straight_and_arc(0.3, 9.0, step=0.5)
    coords = [[a, b] for a, b in zip(lon.tolist(), lat.tolist())]
    line = {"type": "LineString", "coordinates": coords}
    docs = {"line": line, "feature": {"type": "Feature", "geometry": line, "properties": {}},
            "collection": {"type": "FeatureCollection", "features": [
                {"type": "Feature", "geometry": {"type": "Point", "coordinates": coords[0]}, "properties": {}},
                {"type": "Feature", "geometry": {"type": "MultiLineString", "coordinates": [coords]},
                 "properties": {}}]}}
    for name, doc in docs.items():
        file = tmp_path / f"{name}.geojson"
        file.write_text(json.dumps(doc))
        loaded = load_path(file)
        check_straight_and_arc(loaded.path)
    out = tmp_path / "out.geojson"
    save_path_geojson(loaded, out, step=0.5)  # lat/lon every 0.5 m of the fitted path
    again = load_path(out, frame=loaded.frame, noise=0.0)
    s = np.append(np.arange(0.0, loaded.path.length, 0.5), loaded.path.length)
    a = loaded.path.sample(s)
    assert np.max(np.hypot(a["x"] - again.points[:, 0], a["y"] - again.points[:, 1])) < 1e-3
    assert again.path.length == pytest.approx(loaded.path.length, abs=1e-3)
    assert json.loads(out.read_text())["features"][0]["properties"]["frame"] == loaded.frame.to_dict()


def test_geojson_with_two_lines_is_ambiguous(tmp_path):
    line = {"type": "LineString", "coordinates": [[9.0, 0.3], [9.001, 0.3], [9.002, 0.301], [9.003, 0.302]]}
    doc = {"type": "FeatureCollection", "features": [{"type": "Feature", "geometry": line}] * 2}
    file = tmp_path / "two.geojson"
    file.write_text(json.dumps(doc))
    with pytest.raises(PathFormatError, match="2 line strings .*feature="):
        load_path(file)
    assert load_path(file, feature=1).path.length > 300


# --------------------------------------------------------------------------------------------
# NMEA
# --------------------------------------------------------------------------------------------


def _dm(value, width):
    deg = int(abs(value))
    return f"{deg:0{width}d}{(abs(value) - deg) * 60.0:011.8f}"


def nmea_log(lat, lon, headings_true, start=36000.0, no_time=()):
    """GGA + HDT + VTG at 10 Hz from `start` (s of the day, wrapping at midnight), valid checksums
    (pynmea2 renders them); the GGA of the epochs in `no_time` have an empty time field."""
    lines = []
    for k, (a, b, h) in enumerate(zip(lat, lon, headings_true)):
        t = round(start + 0.1 * k, 2) % 86400.0
        stamp = "" if k in no_time else f"{int(t // 3600):02d}{int(t % 3600 // 60):02d}{t % 60:05.2f}"
        gga = pynmea2.GGA("GN", "GGA", (stamp, _dm(a, 2), "N" if a >= 0 else "S", _dm(b, 3),
                                        "E" if b >= 0 else "W", "4", "12", "0.7", "120.0", "M", "47.0", "M", "", ""))
        lines.append(gga.render())
        lines.append(pynmea2.HDT("GN", "HDT", (f"{h:.3f}", "T")).render())
        lines.append(pynmea2.VTG("GN", "VTG", (f"{h:.2f}", "T", "", "M", "1.944", "N", "3.600", "K", "R")).render())
    return lines


def test_nmea_log_with_checksum_errors_dropped_and_garbage_lines(tmp_path):
    lat, lon = geodesic_straight_and_arc(60.0, 10.7)
    n_straight = int(STRAIGHT / 0.1) + 1
    azimuths = np.concatenate([np.full(n_straight, 60.0), np.full(len(lat) - n_straight, np.nan)])
    lines = nmea_log(lat, lon, np.nan_to_num(azimuths, nan=0.0))
    corrupted = []
    for k in (30, 300, 3000):  # GGA sentences
        lines[k] = lines[k].replace(",", ",9", 1)  # a changed field: the checksum no longer matches
        corrupted.append(lines[k])
    del lines[600:630]  # 10 epochs lost
    lines.insert(900, "this is not NMEA")
    lines.insert(1200, pynmea2.GGA("GN", "GGA", ("100101.00", "", "", "", "", "0", "00", "99.9", "", "M", "", "M",
                                                 "", "")).render())  # no fix
    file = tmp_path / "log.nmea"
    file.write_text("\n".join(lines) + "\n")
    bad = ", ".join(str(lines.index(c) + 1) for c in corrupted)
    with pytest.warns(PathDataWarning):
        loaded = load_path(file)
    text = "\n".join(loaded.warnings)
    assert f"3 checksum error(s) skipped (line {bad})" in text and bad.startswith("31, 301, ")
    assert "1 unparsable line(s) skipped (line 901)" in text
    assert "without a fix" in text
    check_straight_and_arc(loaded.path)
    assert loaded.metadata["positions_from"] == "GGA"
    assert loaded.speed[5] == pytest.approx(1.0)
    on_straight = loaded.heading[: n_straight - 30]  # (13 positions lost before the end of the straight)
    assert np.nanmax(np.abs(on_straight - math.radians(30.0))) < 1e-3  # HDT 60° true → 30° CCW from east
    assert loaded.time[1] - loaded.time[0] == pytest.approx(0.1)


@pytest.mark.parametrize("start, crosses_midnight", [(50000.0, False), (86400.0 - 50.0, True)],
                         ids=["afternoon", "midnight"])
def test_nmea_times_with_a_missing_time_field(tmp_path, start, crosses_midnight):
    """An empty GGA time (fix 499, 0.1 s before midnight in the second log) stays NaN and shifts
    no later fix by a day; only a real midnight crossing (after fix 500) adds 86400 s."""
    lat, lon = geodesic_straight_and_arc(60.0, 10.7)
    file = tmp_path / "log.nmea"
    file.write_text("\n".join(nmea_log(lat, lon, np.zeros(len(lat)), start=start, no_time={499})) + "\n")
    loaded = load_path(file)
    t = loaded.time
    assert len(t) == len(lat) and math.isnan(t[499]) and np.all(np.isfinite(np.delete(t, 499)))
    expected = start + 0.1 * np.arange(len(lat))
    assert np.nanmax(np.abs(t - expected)) < 1e-6  # the day unwrapped exactly once, at midnight, or never
    assert (t[-1] > 86400.0) == crosses_midnight
    assert not any("without a fix" in m for m in loaded.warnings)  # no 86400 s "pause"
    check_straight_and_arc(loaded.path)


def test_nmea_rmc_only(tmp_path):
    lat, lon = geodesic_straight_and_arc(0.3, 9.0, step=0.5)
    lines = []
    for k, (a, b) in enumerate(zip(lat, lon)):
        stamp = f"1000{k % 60:02d}.00"
        lines.append(pynmea2.RMC("GP", "RMC", (stamp, "A", _dm(a, 2), "N", _dm(b, 3), "E", "1.94", "60.0",
                                               "010124", "", "")).render())
    file = tmp_path / "rmc.txt"
    file.write_text("\n".join(lines))
    loaded = load_path(file)
    assert loaded.format == "nmea" and loaded.metadata["positions_from"] == "RMC"
    check_straight_and_arc(loaded.path)


# --------------------------------------------------------------------------------------------
# Fields2Cover, ROS bags, local CSV
# --------------------------------------------------------------------------------------------


def fields2cover_text(columns=8):
    """Three 30 m swaths joined by two semicircular turns of radius 3 m (Fields2Cover states)."""
    states = []

    def state(x, y, ang, length, kind):
        z = "0 " if columns == 8 else ""
        last = f"{length}" if columns == 8 else f"{length / 2.0}"  # 7 columns: a duration at 2 m/s
        states.append(f"{x:.6f} {y:.6f} {z}{ang:.6f} 2 {last} 1 {kind}")

    y = 0.0
    for swath in range(3):
        eastward = swath % 2 == 0
        state(0.0 if eastward else 30.0, y, 0.0 if eastward else math.pi, 30.0, 1)
        if swath < 2:  # a turn: chords of 0.1 rad on a circle of radius 3 m, turning left then right
            cx, sign = (30.0, 1.0) if eastward else (0.0, -1.0)
            for k in range(31):
                phi = k * math.pi / 31
                px = cx + sign * 3.0 * math.sin(phi)
                py = y + 3.0 * (1.0 - math.cos(phi))
                chord = 2 * 3.0 * math.sin(math.pi / 62)
                heading = (0.0 if eastward else math.pi) + sign * (phi + math.pi / 62)
                state(px, py, heading, chord, 2)
            y += 6.0
    return "\n".join(states) + "\n"


@pytest.mark.parametrize("columns", [8, 7])
def test_fields2cover_swaths_and_turns_become_named_segments(tmp_path, columns):
    file = tmp_path / "path.txt"
    file.write_text(fields2cover_text(columns))
    loaded = load_path(file)
    assert loaded.format == "fields2cover" and loaded.frame is None
    names = [seg.name for seg in loaded.path.segments]
    assert names == ["swath1", "turn1", "swath2", "turn2", "swath3"]
    turn = 31 * 2 * 3.0 * math.sin(math.pi / 62)  # the polygon of chords: 9.42 m
    expected = np.cumsum([0.0, 30.0, turn, 30.0, turn, 30.0])
    for seg, start, end in zip(loaded.path.segments, expected[:-1], expected[1:]):
        assert seg.start == pytest.approx(start, abs=0.05) and seg.end == pytest.approx(end, abs=0.05)
    mid_turn = 0.5 * (expected[1] + expected[2])
    assert loaded.path.curvature(mid_turn) == pytest.approx(1 / 3.0, rel=0.02)
    assert loaded.path.segment_at(mid_turn) == "turn1"


def test_a_recording_that_doubles_back_and_a_fields2cover_reverse_are_refused(tmp_path):
    """A ≈170° corner that never comes forward again, or a Fields2Cover state driven backward, would
    be fitted with a cusp: refused, naming the line."""
    s = np.linspace(0.0, 30.0, 151)
    back = np.vstack([np.column_stack([s, 0 * s]),
                      np.column_stack([30.0 - s[1:] * math.cos(0.17), s[1:] * math.sin(0.17)])])
    (tmp_path / "pass.csv").write_text("x,y\n" + "".join(f"{x:.4f},{y:.4f}\n" for x, y in back))
    with pytest.raises(PathDataError, match=r"pass.csv: the path doubles back at line 152 \(30.000, 0.000\): a turn "
                                            r"of 170°"):
        load_path(tmp_path / "pass.csv")
    text = fields2cover_text().splitlines()
    fields = text[40].split()
    fields[6] = "-1"  # this state driven backward
    text[40] = " ".join(fields)
    (tmp_path / "plan.txt").write_text("\n".join(text) + "\n")
    with pytest.raises(PathFormatError, match=r"plan.txt: line 41: a state driven backward \(dir -1; 1 such "
                                              r"state\(s\)\): a reference path is followed forward only"):
        load_path(tmp_path / "plan.txt")


def _write_bag(folder, storage, paths_xy, frame_id="map", q_scale=1.0):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(folder, version=8, storage_plugin=plugin) as writer:
        conn = writer.add_connection("/plan", "nav_msgs/msg/Path", typestore=store)
        other = writer.add_connection("/chatter", "std_msgs/msg/String", typestore=store)
        writer.write(other, 1, store.serialize_cdr(T["std_msgs/msg/String"](data="hello"), "std_msgs/msg/String"))
        for k, xy in enumerate(paths_xy):
            stamp = T["builtin_interfaces/msg/Time"](sec=k, nanosec=0)
            header = T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)
            poses = []
            for (x, y), yaw in zip(xy, np.arctan2(np.gradient(xy[:, 1]), np.gradient(xy[:, 0]))):
                pose = T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0),
                    orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=q_scale * math.sin(yaw / 2),
                                                                  w=q_scale * math.cos(yaw / 2)))
                poses.append(T["geometry_msgs/msg/PoseStamped"](header=header, pose=pose))
            msg = T["nav_msgs/msg/Path"](header=header, poses=poses)
            writer.write(conn, (k + 1) * 10**9, store.serialize_cdr(msg, "nav_msgs/msg/Path"))


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_rosbag_nav_msgs_path_last_message(tmp_path, storage):
    truth = Path.from_primitives([straight(10.0), arc(R, 15.0)], start=(5.0, -2.0, 0.3))
    xy = np.column_stack([truth.sample(np.arange(0, truth.length + 1e-9, 0.1))[k] for k in ("x", "y")])
    bag = tmp_path / "bag"
    _write_bag(bag, storage, [xy[:50], xy])  # an old, shorter plan, then the full one
    loaded = load_path(bag)
    assert loaded.format == "rosbag" and loaded.frame is None
    assert loaded.metadata["frame_id"] == "map" and loaded.metadata["topic"] == "/plan"
    assert loaded.path.length == pytest.approx(25.0, rel=5e-4)
    assert loaded.heading[20] == pytest.approx(0.3, abs=1e-3)
    assert 1 / loaded.path.curvature(18.0) == pytest.approx(R, rel=0.01)
    with pytest.raises(PathFormatError, match="no nav_msgs/msg/Path on topic '/nope'"):
        load_path(bag, topic="/nope")


def test_rosbag_pose_yaw_is_ros_nodes_yaw_even_for_non_unit_quaternions(tmp_path):
    """The headings of a bag's poses come from ros_node.yaw_from_quaternion, right for a quaternion
    of norm 2 too (the former copy of the formula, 1 − 2(y² + z²), gave 0.96 rad for 0.3 rad)."""
    from offset_tracking.io.ros_messages import yaw_from_quaternion

    truth = Path.from_primitives([straight(10.0), arc(R, 15.0)], start=(5.0, -2.0, 0.3))
    xy = np.column_stack([truth.sample(np.arange(0, truth.length + 1e-9, 0.1))[k] for k in ("x", "y")])
    _write_bag(tmp_path / "bag", "sqlite3", [xy], q_scale=2.0)
    loaded = load_path(tmp_path / "bag")
    assert loaded.heading[20] == pytest.approx(0.3, abs=1e-3)
    yaw = np.arctan2(np.gradient(xy[:, 1]), np.gradient(xy[:, 0]))
    q = [type("Q", (), {"x": 0.0, "y": 0.0, "z": 2 * math.sin(a / 2), "w": 2 * math.cos(a / 2)}) for a in yaw]
    assert loaded.heading == pytest.approx([yaw_from_quaternion(v) for v in q], abs=1e-12)


def test_plain_xy_csv_and_saved_csv(tmp_path):
    truth = Path.from_primitives([straight(5.0), arc(10.0, 8.0)])
    sample = truth.sample(np.arange(0, truth.length + 1e-9, 0.1))
    file = tmp_path / "xy.csv"
    file.write_text("\n".join(f"{x:.6f},{y:.6f}" for x, y in zip(sample["x"], sample["y"])))
    loaded = load_path(file, noise=0.0)
    assert loaded.frame is None and loaded.path.length == pytest.approx(13.0, abs=1e-4)
    out = tmp_path / "out.csv"
    save_path_csv(loaded, out)
    assert out.read_text().splitlines()[0] == "s,x,y,heading,curvature,segment"


ODD = [straight(10.03, "L1"), arc(20.0, 19.98, name="C1"), arc(15.0, 20.04, "right", "C2"), straight(7.97, "L2")]


def _path1():
    from offset_tracking.scenario import load_scenario

    return load_scenario("path1_rear").build_path()


@pytest.mark.parametrize("writer, frame", [
    ("csv", None), ("csv", "enu"), ("csv", "utm"), ("geojson", "enu"), ("geojson", "utm"), ("csv-odd", "enu")])
def test_a_path_written_by_the_package_reads_back_as_it_was(tmp_path, writer, frame):
    """path 1 (and a variant whose boundaries and end are off the 0.1 m sample grid) → save_path_csv /
    save_path_geojson → load_path: the same segments (±1 cm), frame and geometry (position every
    0.5 m within 1 mm, curvature within 1e-3 1/m away from ±0.5 m of the jumps). Measured: segment
    ends within 2e-7 m, positions within 2e-7 m, curvature within 2e-4 1/m (1.2e-3 at ±0.3 m)."""
    truth = Path.from_primitives(ODD) if writer == "csv-odd" else _path1()
    local = None if frame is None else LocalFrame.around(60.0, 10.7, frame)
    file = tmp_path / ("path.geojson" if writer == "geojson" else "path.csv")
    (save_path_geojson if writer == "geojson" else save_path_csv)(truth, file, frame=local)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        loaded = load_path(file)
    assert (loaded.frame is None) if local is None else (loaded.frame.to_dict() == local.to_dict())
    got = loaded.path
    assert [g.name for g in got.segments] == [g.name for g in truth.segments] == ["L1", "C1", "C2", "L2"]
    for a, b in zip(got.segments, truth.segments):
        assert a.start == pytest.approx(b.start, abs=0.01) and a.end == pytest.approx(b.end, abs=0.01)
    assert got.length == pytest.approx(truth.length, abs=1e-3)
    s = np.arange(0.0, truth.length, 0.5)
    a, b = got.sample(s), truth.sample(s)
    assert np.max(np.hypot(a["x"] - b["x"], a["y"] - b["y"])) < 1e-3
    jumps = np.array([g.end for g in truth.segments[:-1]])
    s = np.arange(0.0, truth.length, 0.01)
    s = s[np.all(np.abs(s[:, None] - jumps[None, :]) > 0.5, axis=1)]
    assert np.max(np.abs(got.curvature_array(s) - truth.curvature_array(s))) < 1e-3


def test_a_geojson_path_written_by_version_0_1_0_still_reads_back_as_it_was(tmp_path):
    """Before the layered layout the writer signed its files 'offset_tracking.path_io.save_path_geojson':
    such a file is still a fitted path (no second smoothing, its segments and frame)."""
    truth, local = _path1(), LocalFrame.around(60.0, 10.7)
    file = tmp_path / "path.geojson"
    save_path_geojson(truth, file, frame=local)
    text = file.read_text(encoding="utf-8")
    assert "offset_tracking.io.paths.save_path_geojson" in text
    file.write_text(text.replace("offset_tracking.io.paths.save_path_geojson",
                                 "offset_tracking.path_io.save_path_geojson"), encoding="utf-8")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        loaded = load_path(file)
    assert loaded.frame.to_dict() == local.to_dict()
    assert [g.name for g in loaded.path.segments] == ["L1", "C1", "C2", "L2"]
    s = np.arange(0.0, truth.length, 0.5)
    a, b = loaded.path.sample(s), truth.sample(s)
    assert np.max(np.hypot(a["x"] - b["x"], a["y"] - b["y"])) < 1e-3


def test_a_frame_given_wins_over_the_stored_one_and_an_explicit_noise_is_used(tmp_path):
    truth = _path1()
    stored, other = LocalFrame.around(60.0, 10.7), LocalFrame.around(60.0, 10.6999)
    save_path_csv(truth, tmp_path / "path.csv", frame=stored)
    loaded = load_path(tmp_path / "path.csv", frame=other)
    assert loaded.frame is other
    assert loaded.points[0] == pytest.approx(other.to_local(60.0, 10.7), abs=1e-6)  # 5.6 m east of the other
    smoothed = load_path(tmp_path / "path.csv", noise=0.015)  # a second smoothing, asked for
    s = np.arange(30.5, 49.5, 0.05)
    assert np.max(np.abs(smoothed.path.curvature_array(s) - truth.curvature_array(s))) > 1e-3


# --------------------------------------------------------------------------------------------
# Bad files
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("content, fmt, message", [
    ("", None, "empty"),
    ("# only a comment\n", "csv", "empty"),
    ("lat,lon\n60.0,10.0\n", None, "1 point"),
    ("\x00\x01\x02garbage", "csv", "binary"),
    ("x,y\n0,0\n1,0\n# relevé du 3 mai\n2,0\n".encode("latin-1"), None, "line 4: not UTF-8 text \\(byte 0xe9\\)"),
    ("x,y\n0,0\n1,0\n".encode("utf-16"), None, "UTF-16 text; save it as UTF-8"),
    ("%%% ??? !!!\nfoo bar baz qux quux corge\n", None, "line 1: the header .* names neither lat/lon"),
    ("foo bar baz qux quux corge\n", None, "cannot tell the format"),
    ("x,y\n0,0\n1,0\n2,abc\n3,0\n", None, "line 4: column 2 \\(y\\): not a number: 'abc'"),
    ("x,y\n0,0 # start\n1,0\n", None, "line 2: column 2 \\(y\\): not a number: '0 # start'"),  # not a comment
    ("lat,lon\n0,0\n1,200\n", None, "line 3: longitude 200.0 outside"),
    ("lat,lon\n0,0\nnan,1\n", None, "line 3: column 1 \\(lat\\): not finite: 'nan'"),
    ('{"type": "LineString", "coordinates": []}', None, ": 0 point\\(s\\); a path needs at least 2"),
    ('{"type": "LineString", "coordinates": [[9.0, 0.3], [NaN, 0.3], [9.1, NaN]]}', None,
     "the geometry position 1: longitude nan is not finite"),
    ('{"type": "LineString", "coordinates": [[9.0, 0.3], [9.1, 91.0], [9.1, NaN]]}', None,
     "the geometry position 1: latitude 91.0 outside ±90° \\(2 bad positions\\)"),
    ('{"type": "LineString", "coordinates": [[true, 0.3], [9.1, 0.3]]}', None, "position 0: expected \\[lon, lat"),
    ('# frame: {"crs": "nonsense", "origin_x": 0, "origin_y": 0}\nlat,lon\n0,0\n0,1\n', None,
     "line 1: the stored frame is not a LocalFrame .*not a valid CRS"),
    ('{"type": "Feature", "geometry": {"type": "LineString", "coordinates": [[9.0, 0.3], [9.1, 0.3]]}, '
     '"properties": {"written_by": "offset_tracking.path_io.save_path_geojson", "length_m": 1, "segments": [{}]}}',
     None, "the feature: properties.segments\\[0\\]: expected \\{name, start_m, end_m\\}"),
    ("speed,heading\n1,2\n", None, "names neither lat/lon"),
    ("hello world\n", "nmea", "no GGA or RMC sentence with a fix"),
    ("{not json", "geojson", "line 1: not valid JSON"),
    ('{"type": "Point", "coordinates": [0, 0]}', None, "no LineString"),
    ("1 2 3\n", "fields2cover", "line 1: 3 fields"),
])
def test_unusable_files_name_the_file_line_and_problem(tmp_path, content, fmt, message):
    text = isinstance(content, str)
    file = tmp_path / ("bad.json" if fmt == "geojson" or text and content.startswith('{"') else "bad.dat")
    file.write_text(content) if text else file.write_bytes(content)  # bytes: another encoding
    with pytest.raises(PathFormatError, match=message) as info:
        load_path(file, fmt)
    assert str(file) in str(info.value)


def test_unknown_format_and_missing_file(tmp_path):
    with pytest.raises(PathFormatError, match="supported: csv, nmea, geojson, fields2cover, rosbag"):
        load_path(__file__, "kml")
    with pytest.raises(PathFormatError, match="no such file"):
        load_path(tmp_path / "nope.csv")


# --------------------------------------------------------------------------------------------
# Cleaning
# --------------------------------------------------------------------------------------------


def test_duplicates_stops_reversal_and_gap_are_reported_where_and_repaired(tmp_path):
    x = list(np.arange(0.0, 20.0, 0.1))  # 200 points along +x
    pts = [(v, 0.0) for v in x]
    pts[50:50] = [pts[50]] * 3  # exact repeats at row 50
    stop_at = len(pts)
    pts += [(20.0 + 0.005 * (-1) ** k, 0.003 * (-1) ** k) for k in range(1, 21)]  # a stop at x = 20
    back = len(pts)
    pts += [(20.0 - 0.1 * k, 0.0) for k in range(1, 16)]  # backing up 1.5 m
    pts += [(18.6 + 0.1 * k, 0.0) for k in range(1, 40)]  # forward again to x = 22.5
    gap_to = len(pts)
    pts += [(30.0 + 0.1 * k, 0.0) for k in range(100)]  # 7.5 m gap, then on to x = 39.9
    pts = np.array(pts)
    with pytest.warns(PathDataWarning) as record:
        cleaned, messages = clean_points(pts)
    assert len(record) == len(messages) == 4
    text = "\n".join(messages)
    assert "3 exact repeat(s) of the previous point dropped (first at index 51 (5.000, 0.000))" in text
    assert f"stop at index {stop_at} (19.995, -0.003): 19 point(s) within 0.05 m dropped" in text
    reversal = re.search(rf"reversal at index {stop_at} \(19.995, -0.003\): the robot backed up ([0-9.]+) m; "
                         rf"29 point\(s\) dropped \(index {back}–index {back + 28}\)", text)
    assert reversal and float(reversal.group(1)) == pytest.approx(19.995 - 18.5, abs=0.006)
    assert f"gap of 7.50 m (median step 0.100 m) from index {gap_to - 1} (22.500, 0.000)" in text
    steps = np.diff(cleaned[:, 0])
    assert np.all(steps > 0)  # monotone in x: no stop, no reversal left
    file = tmp_path / "messy.csv"
    write_csv(file, ["x", "y"], pts)
    with pytest.warns(PathDataWarning):
        loaded = load_path(file)
    assert any("line" in m and "reversal" in m for m in loaded.warnings)
    assert loaded.path.length == pytest.approx(39.9, abs=0.05)


def test_sharp_corner_is_kept_a_path_that_doubles_back_and_a_huge_gap_are_refused():
    corner = np.array([(0, 0), (10, 0), (20, 0), (30, 0), (25, 8.66), (20, 17.32), (15, 25.98)], float)
    with pytest.warns(PathDataWarning, match="sharp turn of 120° at index 3 .*kept"):
        cleaned, _ = clean_points(corner)
    assert len(cleaned) == len(corner)
    back = np.array([(0, 0), (10, 0), (20, 0), (30, 0), (21, 3), (11, 6), (1, 9)], float)
    with pytest.raises(PathDataError, match=r"the path doubles back at index 3 \(30.000, 0.000\): a turn of 162° "
                                            r"\(more than 150°\).*split the points into their forward passes"):
        clean_points(back)
    with pytest.raises(PathDataError, match="gap of 1000.0 m between index 3"):
        clean_points(np.array([(0, 0), (1, 0), (2, 0), (3, 0), (1003, 0), (1004, 0)], float))


def test_lost_fixes_are_reported_with_times():
    pts = np.column_stack([np.arange(0, 10, 0.1), np.zeros(100)])
    t = np.arange(100) * 0.1
    t[60:] += 5.0
    with pytest.warns(PathDataWarning, match="5.1 s without a fix before index 60"):
        clean_points(pts, t)


# --------------------------------------------------------------------------------------------
# Curvature of a path fitted to a noisy recording (the default smoothing of Path.from_points)
# --------------------------------------------------------------------------------------------

SAS = [straight(20.0), arc(10.0, 10.0 * math.pi / 2), straight(20.0)]
PATH1 = [straight(10.0), arc(20.0, 20.0), arc(15.0, 20.0, "right"), straight(8.0)]
MARGIN = 1.5  # m around each curvature jump left out (the fit smears a jump over about ±1 m)


def fit_errors(primitives, step, seed=0, sigma=0.015):
    """Curvature error |c_fit − c_true| at the foot points of the true path's points (every 5 cm,
    away from the jumps) and the lateral distance of those points to the fitted path."""
    truth = Path.from_primitives(primitives, spacing=0.05)
    jumps = np.cumsum([p.length for p in primitives])[:-1]
    sample = truth.sample(np.arange(0.0, truth.length + 1e-9, step))
    rng = np.random.default_rng(seed)
    points = np.column_stack([sample["x"], sample["y"]]) + rng.normal(0.0, sigma, (len(sample["s"]), 2))
    fit = Path.from_points(points, noise=sigma)
    s = np.arange(MARGIN, truth.length - MARGIN, 0.05)
    s = s[np.all(np.abs(s[:, None] - jumps[None, :]) > MARGIN, axis=1)]
    true = truth.sample(s)
    feet = [fit.project(x, y, v - 1.0, v + 1.0, v) for x, y, v in zip(true["x"], true["y"], s)]
    foot_s, lateral = np.array(feet).T
    error = np.abs(fit.curvature_array(foot_s) - true["curvature"])
    in_arc = np.abs(true["curvature"]) > 0
    return {"rms": math.sqrt(np.mean(error**2)), "p95": np.percentile(error, 95), "max_arc": error[in_arc].max(),
            "projection_rms": math.sqrt(np.mean(lateral**2)), "projection_max": np.abs(lateral).max()}


@pytest.mark.parametrize("primitives", [SAS, PATH1], ids=["straight-arc-straight", "path1"])
@pytest.mark.parametrize("step", [0.1, 0.2])
def test_curvature_from_a_noisy_rtk_recording(primitives, step):
    """1.5 cm noise per axis, points every 0.1 / 0.2 m (10 Hz at 1 / 2 m/s), default smoothing.
    Measured (seeds 0–2): RMS 0.0031–0.0045 1/m, p95 0.0058–0.0085 1/m, max in arcs 0.0067–0.0097 1/m,
    projection RMS 2.5–4.9 mm (max 7.6–16.4 mm)."""
    e = fit_errors(primitives, step)
    assert e["rms"] < 0.006 and e["p95"] < 0.012 and e["max_arc"] < 0.015
    assert e["projection_rms"] < 0.006 and e["projection_max"] < 0.02


def test_the_default_smoothing_beats_a_third_and_three_times_it(monkeypatch):
    default = path_module.SMOOTHING_PER_NOISE2
    score = {}
    for factor in (1 / 3, 1.0, 3.0):
        monkeypatch.setattr(path_module, "SMOOTHING_PER_NOISE2", default * factor)
        errors = [fit_errors(p, 0.1) for p in (SAS, PATH1)]
        score[factor] = max(e["max_arc"] for e in errors) + max(e["projection_rms"] for e in errors)
    assert score[1.0] < score[1 / 3] and score[1.0] < score[3.0]


def test_loaded_paths_ignore_points_that_cannot_matter():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        pts, messages = clean_points(np.column_stack([np.arange(0, 5, 0.1), np.zeros(50)]))
    assert messages == [] and len(pts) == 50


def test_scenario_points_file_in_any_format(tmp_path):
    import tomllib

    from offset_tracking.scenario import Scenario, ScenarioError, builtin_scenario_text

    lat, lon = geodesic_straight_and_arc(60.0, 10.7, step=0.5)
    (tmp_path / "row.geojson").write_text(json.dumps(
        {"type": "LineString", "coordinates": [[b, a] for a, b in zip(lat.tolist(), lon.tolist())]}))
    data = tomllib.loads(builtin_scenario_text("path1_rear"))
    data["path"] = {"points_file": "row.geojson", "noise": 0.005}
    check_straight_and_arc(Scenario.from_dict(data, base_dir=str(tmp_path)).build_path())
    (tmp_path / "row.txt").write_text(fields2cover_text())
    data["path"] = {"points_file": "row.txt", "format": "fields2cover"}
    assert Scenario.from_dict(data, base_dir=str(tmp_path)).build_path().segments[1].name == "turn1"
    data["path"] = {"points_file": "row.txt", "format": "nmea"}
    with pytest.raises(ScenarioError, match="path.points_file: .*row.txt: no GGA or RMC"):
        Scenario.from_dict(data, base_dir=str(tmp_path)).build_path()


def test_a_recording_in_a_scenario_is_smoothed_as_path_info_smooths_it(tmp_path):
    """Without path.noise, a scenario's points_file is fitted with the format's default noise (as
    `path info` and load_path do), not interpolated: an RTK recording of a straight and an R 15 m
    turn gives a clean curvature and a run that reaches the end; noise = 0 interpolates the noise."""
    import tomllib

    from offset_tracking.scenario import Scenario, builtin_scenario_text
    from offset_tracking.simulation import simulate

    truth = Path.from_primitives([straight(20.0), arc(R, 15.0), straight(10.0)])
    s = np.arange(0.0, truth.length, 0.1)
    xy = np.column_stack([truth.sample(s)[k] for k in ("x", "y")])
    xy += np.random.default_rng(1).normal(0.0, 0.015, xy.shape)
    np.savetxt(tmp_path / "row.csv", xy, delimiter=",", header="x,y", comments="")
    data = tomllib.loads(builtin_scenario_text("path1_rear"))
    data["path"] = {"points_file": "row.csv"}
    scenario = Scenario.from_dict(data, base_dir=str(tmp_path))
    assert scenario.path.noise is None
    fitted = scenario.build_path()
    shown = load_path(tmp_path / "row.csv").path  # what `offset-tracking path info row.csv` shows
    assert np.array_equal(fitted.curvature_array(s), shown.curvature_array(s))
    assert np.max(np.abs(fitted.curvature_array(np.linspace(2.0, 18.0, 100)))) < 0.02
    run = simulate(scenario)
    assert run.termination == "end" and run.metrics["all"]["max_abs"] < 0.3
    data["path"]["noise"] = 0.0  # asked for: the points interpolated, noise and all
    raw = Scenario.from_dict(data, base_dir=str(tmp_path)).build_path()
    assert np.max(np.abs(raw.curvature_array(np.linspace(2.0, 18.0, 100)))) > 1.0
