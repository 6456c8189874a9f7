"""Generate the built-in scenario library (docs/scenarios.md): its data files and its TOML files.

Writes, under src/offset_tracking/scenario/library/:

- data/sinuous_row.csv: a recorded sinuous crop row, y = A sin(2πx/λ) sampled every 0.2 m of x
  with seeded Gaussian RTK-like noise (σ = 1.5 cm per axis);
- data/coverage.f2c: a coverage planner's output in Fields2Cover's text format (``x y z angle
  velocity len dir type`` per state): three 40 m swaths 10 m apart joined by R 5 m semicircles;
- one TOML file per kind, implement side and speed (``<kind>_<side>[_v<speed>].toml``);
- one TOML file per moving arrangement and path (``<kind>_towed.toml``: a towed implement on a
  drawbar; ``<kind>_sideshift.toml``: the rear implement on a side-shift frame; ``<kind>_towed_sideshift.toml``:
  the towed implement carrying that frame), docs/implements.md.

Everything is deterministic (fixed seed, fixed formatting): running it again rewrites the same
bytes, which tests/test_library.py checks. Run from the repository root:

    python benchmarks/make_library_data.py          # write the files
    python benchmarks/make_library_data.py --check  # only report files that would change
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "src" / "offset_tracking" / "scenario" / "library"
DATA = SCENARIOS / "data"

# ---- the robot (path 1's) and the paper's Table 1 gains --------------------------------------

WHEELBASE = 1.5
STEERING_LIMIT = 0.6
GAINS = {  # Table 1 of the paper, per implement side
    "rear": {"convergence_rate": 0.1, "heading_gain": 0.6, "horizon": 2.0, "horizon_step": 0.15},
    "front": {"convergence_rate": 0.25, "heading_gain": 0.3, "horizon": 1.5, "horizon_step": 0.15},
}
IMPLEMENT = {"rear": (-2.0, -0.5), "front": (2.0, -0.5)}
SIDE_TOOL = {"rear": (-1.5, -1.8), "front": (1.5, -1.8)}

# ---- dimensions --------------------------------------------------------------------------------

SINE_AMPLITUDE = 1.5      # m
SINE_WAVELENGTH = 25.0    # m
SINE_LENGTH = 100.0       # m of x: four whole periods (starts and ends on the row's axis)
SINE_STEP = 0.2           # m of x between recorded points
SINE_STRAIGHT = 10.0      # m, straight approach and exit along the sine's tangent at its ends
SINE_NOISE = 0.015        # m, σ per axis (RTK GNSS)
SINE_SEED = 20250613

TURN_RADIUS = 5.0         # m, headland turns (U-turns, coverage turns)
CLOTHOID = 4.0            # m, curvature 0 -> 1/R (and back) of the clothoid U-turn
HEADLAND_STRAIGHT = 15.0  # m, row before and after a U-turn

SWATH_LENGTH = 40.0       # m
SWATH_SPACING = 10.0      # m = 2 R: a semicircle joins two swaths
SWATHS = 3
TURN_STATE = 0.2          # m, target length of one state of a discretised turn (≤ the reader's 0.25 m)

SPEEDS = (0.5, 1.0, 2.0)  # m/s; the files at 0.5 and 2 m/s exist for these kinds:
SPEED_KINDS = ("uturn", "s_bends")


# ---- data files ----------------------------------------------------------------------------------


def _sine_tangent() -> float:
    """Heading (rad) of the sine at its inflections x = 0 and x = SINE_LENGTH."""
    return math.atan(SINE_AMPLITUDE * 2.0 * math.pi / SINE_WAVELENGTH)


def sinuous_exact() -> np.ndarray:
    """The row without noise: a SINE_STRAIGHT m straight approach along the sine's tangent at x = 0,
    the sine over x = 0..SINE_LENGTH every SINE_STEP m of x, a straight exit along its tangent at
    the end. The sine's curvature is 0 at these inflections, so the joins are curvature-continuous."""
    phi = _sine_tangent()
    n = int(round(SINE_STRAIGHT / SINE_STEP))
    d = np.arange(n) * SINE_STEP  # arc length along the straights, one point every SINE_STEP m
    x = np.arange(0.0, SINE_LENGTH + 1e-9, SINE_STEP)
    y = SINE_AMPLITUDE * np.sin(2.0 * math.pi * x / SINE_WAVELENGTH)
    approach = np.column_stack([-(SINE_STRAIGHT - d) * math.cos(phi), -(SINE_STRAIGHT - d) * math.sin(phi)])
    exit_ = np.column_stack([x[-1] + d[1:] * math.cos(phi), y[-1] + d[1:] * math.sin(phi)])
    last = np.array([[x[-1] + SINE_STRAIGHT * math.cos(phi), y[-1] + SINE_STRAIGHT * math.sin(phi)]])
    return np.vstack([approach, np.column_stack([x, y]), exit_, last])


def sinuous_points() -> np.ndarray:
    """Recorded points of the sinuous row: the exact row plus seeded Gaussian noise on x and y."""
    pts = sinuous_exact()
    # The legacy RandomState: NumPy keeps its stream fixed across versions (Generator's may change),
    # so the committed file stays reproducible.
    rng = np.random.RandomState(SINE_SEED)
    return pts + rng.normal(0.0, SINE_NOISE, size=pts.shape)


def sine_arc_length(x_end: float) -> float:
    """Arc length of the exact sine from x = 0 to x_end (m), by Simpson's rule on 0.01 m."""
    n = max(2, int(math.ceil(x_end / 0.01)) // 2 * 2)
    x = np.linspace(0.0, x_end, n + 1)
    k = 2.0 * math.pi / SINE_WAVELENGTH
    f = np.sqrt(1.0 + (SINE_AMPLITUDE * k * np.cos(k * x)) ** 2)
    h = x_end / n
    return float(h / 3.0 * (f[0] + f[-1] + 4.0 * f[1:-1:2].sum() + 2.0 * f[2:-1:2].sum()))


def sinuous_csv() -> str:
    pts = sinuous_points()
    lines = [
        f"# Recorded sinuous crop row (synthetic): a {SINE_STRAIGHT:g} m straight approach along the tangent at x = 0,",
        f"# y = {SINE_AMPLITUDE:g} sin(2 pi x / {SINE_WAVELENGTH:g}) m for x = 0..{SINE_LENGTH:g} m every {SINE_STEP:g} m "
        f"of x, a {SINE_STRAIGHT:g} m straight",
        f"# exit along the tangent at x = {SINE_LENGTH:g} (points every {SINE_STEP:g} m on the straights), plus "
        "seeded Gaussian",
        f"# noise sigma = {SINE_NOISE:g} m per axis (RTK GNSS, seed {SINE_SEED}). Local x (east), y (north), m.",
        "# Generated by benchmarks/make_library_data.py; do not edit by hand.",
        "x,y",
    ]
    lines += [f"{x:.4f},{y:.4f}" for x, y in pts]
    return "\n".join(lines) + "\n"


def coverage_states() -> list[tuple[float, float, float, float, int]]:
    """States (x, y, angle, len, type) of the coverage path: swaths along ±x, 10 m apart, joined by
    semicircles of radius SWATH_SPACING / 2 (left after the first swath, right after the second,
    ...), each discretised into states of equal length ≤ TURN_STATE whose points lie on the circle,
    angle the tangent there and len the arc length to the next state."""
    radius = SWATH_SPACING / 2.0
    n_turn = math.ceil(math.pi * radius / TURN_STATE)
    step = math.pi * radius / n_turn
    states = []
    x, y, th = 0.0, 0.0, 0.0
    for k in range(SWATHS):
        states.append((x, y, th, SWATH_LENGTH, 1))
        x += SWATH_LENGTH * math.cos(th)
        y += SWATH_LENGTH * math.sin(th)
        if k == SWATHS - 1:
            break
        turn = 1.0 if k % 2 == 0 else -1.0  # left, then right: a boustrophedon towards +y
        cx, cy = x - turn * radius * math.sin(th), y + turn * radius * math.cos(th)
        for j in range(n_turn):
            phi = th + turn * j * step / radius
            px = cx + turn * radius * math.sin(phi)
            py = cy - turn * radius * math.cos(phi)
            states.append((px, py, phi, step, 2))
        th = th + turn * math.pi
        x, y = cx + turn * radius * math.sin(th), cy - turn * radius * math.cos(th)
    return states


def coverage_f2c() -> str:
    lines = []
    for x, y, ang, length, kind in coverage_states():
        ang = math.atan2(math.sin(ang), math.cos(ang))  # Fields2Cover writes angles in (-pi, pi]
        lines.append(f"{x:.6f} {y:.6f} 0 {ang:.6f} 1 {length:.6f} 1 {kind}")
    return "\n".join(lines) + "\n"


# ---- scenario files ----------------------------------------------------------------------------


def _num(v: float) -> str:
    return repr(float(v))


def straight(length: float, name: str) -> str:
    return f'{{ type = "straight", length = {_num(length)}, name = "{name}" }}'


def arc(radius: float, length: float, direction: str, name: str) -> str:
    return (f'{{ type = "arc", radius = {_num(radius)}, length = {_num(length)}, '
            f'direction = "{direction}", name = "{name}" }}')


def clothoid(length: float, c0: float, c1: float, name: str) -> str:
    return (f'{{ type = "clothoid", length = {_num(length)}, curvature_start = {_num(c0)}, '
            f'curvature_end = {_num(c1)}, name = "{name}" }}')


def uturn_arc_length(radius: float = TURN_RADIUS, entry: float = CLOTHOID) -> float:
    """Arc length of the circular part so that two clothoids of ``entry`` m (0 -> 1/R and back)
    and the arc turn the heading by π in total (each clothoid turns it by entry / 2R)."""
    return radius * (math.pi - entry / radius)


def uturn_primitives(prefix: str, direction: str) -> list[str]:
    c = (1.0 if direction == "left" else -1.0) / TURN_RADIUS
    return [
        clothoid(CLOTHOID, 0.0, c, f"{prefix}in"),
        arc(TURN_RADIUS, uturn_arc_length(), direction, f"{prefix}arc"),
        clothoid(CLOTHOID, c, 0.0, f"{prefix}out"),
    ]


@dataclass
class Kind:
    name: str
    summary: str            # description (one line)
    comment: str            # header comment (lines without the leading '# ')
    path: str               # the [path] table's body
    implement: dict[str, tuple[float, float]] = field(default_factory=lambda: IMPLEMENT)
    initial: tuple[float, float] = (0.0, 0.0)  # lateral_offset (m), heading_error (rad)
    lost_distance: float = 2.0  # m: the rear axle or the implement this far from the path is lost


def _segments(prims: list[str]) -> str:
    return "segments = [\n" + "".join(f"  {p},\n" for p in prims) + "]"


KINDS = [
    Kind(
        "row_offset",
        "Straight 60 m row entered with the implement 0.3 m left of it and the robot 0.1 rad off its heading",
        "A straight 60 m crop row entered badly: the implement starts 0.3 m to the left of the row with\n"
        "the robot heading 0.1 rad further left (diverging). Segments: 'entry' (the first 20 m, where the\n"
        "law must converge) and 'row' (the remaining 40 m, where it must hold the row).",
        _segments([straight(20.0, "entry"), straight(40.0, "row")]),
        initial=(0.3, 0.1),
    ),
    Kind(
        "sinuous_row",
        "Recorded sinuous row: 10 m approach, y = 1.5 sin(2 pi x / 25) m over 100 m of x, 10 m exit, RTK noise 1.5 cm (data/sinuous_row.csv)",
        "A recorded sinuous crop row: a 10 m straight approach along the tangent at x = 0 (heading\n"
        "0.36 rad), y = 1.5 sin(2 pi x / 25) m over x = 0..100 m (four periods, minimum radius 10.6 m),\n"
        "a 10 m straight exit; points every 0.2 m with seeded RTK-like noise 1.5 cm per axis\n"
        "(data/sinuous_row.csv, written by benchmarks/make_library_data.py). The fit smooths with the\n"
        "file's noise. Segments: 'approach', one per period ('wave1'..'wave4'), 'exit', at the exact\n"
        "row's arc lengths (the fitted path is 2.5 cm shorter than the exact row's 123.46 m).",
        "",  # filled below (needs the arc lengths)
    ),
    Kind(
        "s_bends",
        "S-bends with direct curvature steps: straight 10, left R 10 (15 m), right R 8 (15 m), left R 12 (12 m), straight 10",
        "S-bends with direct curvature steps (+0.1 -> -0.125 -> +0.083 1/m): a field-edge or contour row.",
        _segments([straight(10.0, "straight_in"), arc(10.0, 15.0, "left", "left_R10"),
                   arc(8.0, 15.0, "right", "right_R8"), arc(12.0, 12.0, "left", "left_R12"),
                   straight(10.0, "straight_out")]),
    ),
    Kind(
        "uturn",
        "Headland U-turn (left) with clothoid entry and exit: straight 15, clothoid 4 m, arc R 5 m, clothoid 4 m, straight 15",
        "Headland U-turn to the left with continuous curvature: straight 15 m, clothoid 0 -> 0.2 1/m over\n"
        "4 m, arc R 5 m (11.708 m), clothoid back to 0 over 4 m, straight 15 m; heading change pi. The\n"
        "return row is 10.27 m to the left; the turn reaches 7.0 m beyond the row's end. Steady turning\n"
        "on the arc with the implement on it needs a rear-axle radius sqrt(R^2 - I_s^2) + I_y = 4.08 m,\n"
        "delta = 0.352 rad (limit 0.6 rad).",
        _segments([straight(HEADLAND_STRAIGHT, "row_in"), *uturn_primitives("turn_", "left"),
                   straight(HEADLAND_STRAIGHT, "row_out")]),
    ),
    Kind(
        "uturn_semicircle",
        "Headland U-turn (left) without clothoids: straight 15, semicircle R 5 m (curvature steps), straight 15",
        "Headland U-turn to the left without clothoids: straight 15 m, semicircle R 5 m (curvature steps\n"
        "0 -> 0.2 -> 0 1/m), straight 15 m; the return row 10 m to the left.",
        _segments([straight(HEADLAND_STRAIGHT, "row_in"), arc(TURN_RADIUS, math.pi * TURN_RADIUS, "left", "turn"),
                   straight(HEADLAND_STRAIGHT, "row_out")]),
    ),
    Kind(
        "long_pass",
        "Long pass with headland turns: approach 10, clothoid U-turn left, 400 m pass, clothoid U-turn right, 10 m",
        "A long pass between two headland turns: approach 10 m, clothoid U-turn to the left (as in\n"
        "'uturn'), a 400 m pass, clothoid U-turn to the right, 10 m into the next row. It tests holding\n"
        "a row for 6-7 minutes after a turn, and both turn directions.",
        _segments([straight(10.0, "approach"), *uturn_primitives("turn1_", "left"), straight(400.0, "pass"),
                   *uturn_primitives("turn2_", "right"), straight(10.0, "exit")]),
    ),
    Kind(
        "coverage",
        "Coverage planner output (Fields2Cover text format): 3 swaths of 40 m, 10 m apart, R 5 m semicircle turns (data/coverage.f2c)",
        "A coverage planner's output in Fields2Cover's text format (data/coverage.f2c, written by\n"
        "benchmarks/make_library_data.py): three 40 m swaths 10 m apart (boustrophedon), joined by R 5 m\n"
        "semicircles discretised into 0.199 m states. The reader names the segments swath1, turn1,\n"
        "swath2, turn2, swath3. The states are exact vertices of a planned path, so the fit interpolates\n"
        "them (noise 0: within 0.2 mm of the plan, each curvature step spread over 0.4 m); the reader's\n"
        "default for planned paths (0.005 m) would cut the turns by 8 mm and spread the steps over 2 m.",
        'points_file = "data/coverage.f2c"\nformat = "fields2cover"\n'
        'noise = 0.0                      # m: exact planner vertices, interpolated',
    ),
    Kind(
        "side_tool",
        "Side-mounted tool (I_y = -1.8 m) on a gentle S-bend: straight 10, left R 15 (20 m), right R 15 (20 m), straight 10",
        "A side-mounted tool (inter-row mower, side hoe) 1.8 m to the right of the robot's axis, on a\n"
        "gentle S-bend: straight 10 m, left arc R 15 m for 20 m, right arc R 15 m for 20 m, straight 10 m.\n"
        "Steady turning with the tool on the path: rear-axle radius sqrt(R^2 - I_s^2) + I_y = 13.1 m\n"
        "(left) / 16.7 m (right), |c I_s| = 0.1.",
        _segments([straight(10.0, "straight_in"), arc(15.0, 20.0, "left", "left_R15"),
                   arc(15.0, 20.0, "right", "right_R15"), straight(10.0, "straight_out")]),
        implement=SIDE_TOOL,
        lost_distance=4.0,
    ),
]


def _sinuous_path_body() -> str:
    period = sine_arc_length(SINE_WAVELENGTH)  # the same for every period
    n = int(round(SINE_LENGTH / SINE_WAVELENGTH))
    bounds = [0.0] + [SINE_STRAIGHT + k * period for k in range(n + 1)] + [2 * SINE_STRAIGHT + n * period]
    names = ["approach"] + [f"wave{k + 1}" for k in range(n)] + ["exit"]
    segs = "".join(f'  {{ name = "{nm}", start = {a:.3f}, end = {b:.3f} }},\n'
                   for nm, a, b in zip(names, bounds[:-1], bounds[1:]))
    return ('points_file = "data/sinuous_row.csv"\nformat = "csv"\n'
            f"noise = {SINE_NOISE}                     # m: the file's noise (sets the smoothing)\n"
            f"named_segments = [                 # arc length of the exact row\n{segs}]")


KINDS[1].path = _sinuous_path_body()


def _speed_tag(v: float) -> str:
    return "" if v == 1.0 else "_v" + (f"{v:g}".replace(".", "p"))


def scenario_toml(kind: Kind, side: str, speed: float = 1.0) -> tuple[str, str]:
    name = f"{kind.name}_{side}{_speed_tag(speed)}"
    i_s, i_y = kind.implement[side]
    g = GAINS[side]
    lateral_offset, heading_error = kind.initial
    comment = "\n".join(f"# {line}" for line in kind.comment.splitlines())
    speed_note = "" if speed == 1.0 else f" at {speed:g} m/s"
    lost_note = ("" if kind.lost_distance == 2.0 else
                 f": the rear axle runs {abs(i_y):g} m beside the path, so 2 m + |I_y|")
    start = "" if "points_file" in kind.path else "start = [0.0, 0.0, 0.0]          # x (m), y (m), heading (rad)\n"
    text = f"""# Built-in scenario library (docs/scenarios.md): '{kind.name}', {side} implement{speed_note}.
{comment}
# Written by benchmarks/make_library_data.py; edit that script, not this file.
name = "{name}"
description = "{kind.summary}; {side} implement ({i_s:g}, {i_y:g}) m, {speed:g} m/s, optimal predictive law with the paper's Table 1 ({side}) parameters"

[path]
{start}{kind.path}

[vehicle]
wheelbase = {WHEELBASE}                  # L (m)
steering_limit = {STEERING_LIMIT}             # δ_max (rad): rear-axle turning radius ≥ {WHEELBASE / math.tan(STEERING_LIMIT):.2f} m

[actuator]
time_constant = 0.3              # τ (s), first-order steering lag
rate_limit = 0.5                 # δ̇_max (rad/s)

[implement]
longitudinal = {i_s}              # I_s (m), + in front of the rear axle
lateral = {i_y}                  # I_y (m), + to the left

[controller]
law = "optimal_predictive"
convergence_rate = {g['convergence_rate']}          # λ (1/m)
heading_gain = {g['heading_gain']}               # k_θ (1/m)
horizon = {g['horizon']}                    # s_h (m)
horizon_step = {g['horizon_step']}              # s_t (m)

[initial]
implement_s = 0.0                # the implement starts at s = 0 ...
lateral_offset = {lateral_offset}             # ... this far left of the path (m) ...
heading_error = {heading_error}              # ... with the robot this far off the path heading (rad)

[simulation]
speed = {speed}                      # v (m/s)
control_period = 0.05            # s
integration_step = 0.01          # s
lost_distance = {kind.lost_distance}              # m{lost_note}
"""
    return name, text


# ---- implements that move (docs/implements.md) ---------------------------------------------------

#: The towed implement: hitch 0.5 m behind the rear axle, 3 m drawbar, working point on the
#: implement's axle, in line 3.5 m behind the rear axle.
TOWED = {"hitch_longitudinal": -0.5, "hitch_lateral": 0.0, "drawbar": 3.0, "working_longitudinal": 0.0,
         "working_lateral": 0.0}
#: The side-shift frame (a camera-guided hoe's): ±0.15 m, lag 0.1 s, 0.3 m/s, 1 mm dead band.
SIDE_SHIFT = {"stroke": 0.15, "time_constant": 0.1, "rate_limit": 0.3, "dead_band": 0.001}
PATH1 = _segments([straight(10.0, "L1"), arc(20.0, 20.0, "left", "C1"), arc(15.0, 20.0, "right", "C2"),
                   straight(8.0, "L2")])
#: The paths of the moving arrangements: path 1 and four kinds of the library.
MOVING_PATHS = {"path1": ("Paper-like validation path 1 (L1 10, C1 R 20 left 20 m, C2 R 15 right 20 m, L2 8)", PATH1),
                **{k.name: (k.summary, k.path) for k in KINDS if k.name in ("uturn", "s_bends", "sinuous_row",
                                                                         "long_pass")}}
ARRANGEMENTS = {
    "towed": ("towed implement (hitch 0.5 m behind the rear axle, drawbar 3 m)", "towed_preview",
              ("towed_path_shift", "optimal_preview")),
    "sideshift": ("rear implement (-2, -0.5) m on a side-shift frame (±0.15 m, lag 0.1 s)", "sideshift_coordinated",
                  ("sideshift_only", "optimal_preview")),
    "towed_sideshift": ("towed implement (hitch 0.5 m behind the rear axle, drawbar 3 m) on a side-shift frame "
                        "(±0.15 m, lag 0.1 s)", "sideshift_coordinated", ("sideshift_only", "towed_preview")),
}


def _table(fields: dict[str, float]) -> str:
    return "".join(f"{k} = {v!r}\n" for k, v in fields.items())


def moving_toml(kind: str, arrangement: str) -> tuple[str, str]:
    name = f"{kind}_{arrangement}"
    summary, path = MOVING_PATHS[kind]
    what, law, alternatives = ARRANGEMENTS[arrangement]
    start = "" if "points_file" in path else "start = [0.0, 0.0, 0.0]          # x (m), y (m), heading (rad)\n"
    if arrangement in ("towed", "towed_sideshift"):
        implement = ("# (I_s, I_y) is filled in: the working point in line with the tractor, (-3.5, 0) m\n"
                     "[implement.towed]\n" + _table(TOWED))
        if arrangement == "towed_sideshift":  # the frame on the implement: it shifts the working point
            implement += "\n[implement.side_shift]\n" + _table(SIDE_SHIFT)
    else:
        i_s, i_y = IMPLEMENT["rear"]
        implement = (f"longitudinal = {i_s}              # I_s (m): the working point, shift centred\n"
                     f"lateral = {i_y}\n\n[implement.side_shift]\n" + _table(SIDE_SHIFT))
    alts = "".join(f'\n[[alternatives]]\nlaw = "{a}"\n' for a in alternatives)
    text = f"""# Built-in scenario library (docs/implements.md): '{kind}' with a {what}.
# Written by benchmarks/make_library_data.py; edit that script, not this file.
name = "{name}"
description = "{summary}; {what}, 1 m/s, law {law}"

[path]
{start}{path}

[vehicle]
wheelbase = {WHEELBASE}                  # L (m)
steering_limit = {STEERING_LIMIT}             # δ_max (rad)

[actuator]
time_constant = 0.3              # τ (s), first-order steering lag
rate_limit = 0.5                 # δ̇_max (rad/s)

[implement]
{implement}
[controller]
law = "{law}"
{alts}
[simulation]
speed = 1.0                      # v (m/s)
control_period = 0.05            # s
integration_step = 0.01          # s
lost_distance = 2.0              # m
"""
    return name, text


def moving_names() -> list[str]:
    """Names of the library's scenarios with an implement that moves."""
    return sorted(f"{k}_{a}" for k in MOVING_PATHS for a in ARRANGEMENTS)


def all_files() -> dict[Path, str]:
    files = {DATA / "sinuous_row.csv": sinuous_csv(), DATA / "coverage.f2c": coverage_f2c()}
    for kind in KINDS:
        for side in ("rear", "front"):
            speeds = SPEEDS if kind.name in SPEED_KINDS else (1.0,)
            for v in speeds:
                name, text = scenario_toml(kind, side, v)
                files[SCENARIOS / f"{name}.toml"] = text
    for kind in MOVING_PATHS:
        for arrangement in ARRANGEMENTS:
            name, text = moving_toml(kind, arrangement)
            files[SCENARIOS / f"{name}.toml"] = text
    return files


def library_names() -> list[str]:
    """Names of the library's scenarios (the TOML files this script writes)."""
    return sorted(p.stem for p in all_files() if p.suffix == ".toml")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="write nothing; exit 1 if a file would change")
    args = ap.parse_args(argv)
    changed = []
    for file, text in all_files().items():
        old = file.read_text(encoding="utf-8") if file.exists() else None
        if old != text:
            changed.append(file)
            if not args.check:
                file.parent.mkdir(parents=True, exist_ok=True)
                file.write_text(text, encoding="utf-8")
    for file in changed:
        print(("would change " if args.check else "wrote ") + str(file.relative_to(ROOT)))
    return 1 if (args.check and changed) else 0


if __name__ == "__main__":
    sys.exit(main())
