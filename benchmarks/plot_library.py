"""Plan view of every path of the built-in scenario library: docs/img/library.png.

One panel per kind (the rear-implement file; the front one has the same path), each segment in its
own colour, the start marked by a triangle pointing along the path's heading. Run from the
repository root:

    python benchmarks/plot_library.py [--out docs/img/library.png]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from make_library_data import KINDS, SCENARIOS  # noqa: E402

from offset_tracking.scenario import load_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def draw(ax: plt.Axes, name: str) -> None:
    sc = load_scenario(SCENARIOS / f"{name}.toml")
    path = sc.build_path()
    s = np.linspace(0.0, path.length, max(2, int(path.length / 0.05)) + 1)
    p = path.sample(s)
    ax.plot(p["x"], p["y"], color="0.75", lw=1.0, zorder=1)
    colours = plt.get_cmap("tab10")
    for k, seg in enumerate(path.segments):
        m = seg.contains(s)
        ax.plot(p["x"][m], p["y"][m], color=colours(k % 10), lw=2.2, label=seg.name, zorder=2)
    x0, y0, th0, _ = path.pose(0.0)
    span = max(np.ptp(p["x"]), np.ptp(p["y"]))
    ax.plot([x0], [y0], "o", color="k", markersize=6, zorder=3, label="start")
    ax.annotate("", xy=(x0 + 0.07 * span * math.cos(th0), y0 + 0.07 * span * math.sin(th0)), xytext=(x0, y0),
                arrowprops={"arrowstyle": "-|>", "color": "k", "lw": 1.5}, zorder=3)
    ini = sc.initial
    if ini.lateral_offset or ini.heading_error:  # where the implement starts, off the path
        ix, iy = x0 - ini.lateral_offset * math.sin(th0), y0 + ini.lateral_offset * math.cos(th0)
        ax.plot([ix], [iy], "x", color="crimson", markersize=8, mew=2, zorder=3,
                label=f"implement at start ({ini.lateral_offset:+g} m, {ini.heading_error:+g} rad)")
    ax.set_title(f"{name.removesuffix('_rear')}  ({path.length:.0f} m)", fontsize=10)
    ax.grid(True, lw=0.4, alpha=0.5)
    ax.tick_params(labelsize=8)
    ax.legend(fontsize=6.5, loc="best", ncol=2 if len(path.segments) > 5 else 1, framealpha=0.8)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "img" / "library.png"))
    args = ap.parse_args(argv)
    names = [f"{kind.name}_rear" for kind in KINDS]
    fig, axes = plt.subplots(4, 2, figsize=(11, 15))
    for ax, name in zip(axes.flat, names):
        draw(ax, name)
        if name.startswith("long_pass"):
            ax.set_title(ax.get_title() + " — axes not to scale", fontsize=10)
        else:
            ax.set_aspect("equal", adjustable="datalim")
    for ax in axes[-1]:
        ax.set_xlabel("x (m, east)", fontsize=8)
    for ax in axes[:, 0]:
        ax.set_ylabel("y (m, north)", fontsize=8)
    fig.suptitle("Built-in scenario library: reference paths (segments coloured; start: dot and arrow)", fontsize=12)
    fig.tight_layout(rect=(0, 0, 1, 0.98))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
