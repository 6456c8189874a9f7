"""Quick start: build a path, choose a law, simulate, read the metrics, plot.

Run it with ``python examples/quickstart.py [OUT_FOLDER]`` (``make test`` runs it too)."""

import sys
from pathlib import Path as FilePath

import offset_tracking as ot

out = FilePath(sys.argv[1] if len(sys.argv) > 1 else "out")

# 1. A reference path from primitives (metres; curvature > 0 to the left) ...
path = ot.Path.from_primitives([ot.straight(10.0, "row"), ot.arc(15.0, 20.0, "left", "turn"),
                                ot.straight(10.0, "next row")])
print(f"path: {path.length:.1f} m, segments {[s.name for s in path.segments]}")

# 2. ... and a scenario to run on it: a built-in one (offset-tracking scenario list), with the
#    implement 2 m behind the rear axle and 0.5 m to the right, the paper's law and its gains.
scenario = ot.load_scenario("path1_rear")
run = ot.simulate(scenario.build(path=path))
m = run.metrics["all"]
print(f"{scenario.controller.law}: {run.termination}, max |e_I| = {m['max_abs']:.3f} m, "
      f"median |e_I| = {m['median_abs']:.3f} m")

# 3. Another law, with its defaults for this implement (the paper's gains where it gives them).
preview = ot.simulate(scenario.build(ot.default_params("optimal_preview", scenario.implement), path=path))
print(f"optimal_preview: max |e_I| = {preview.metrics['all']['max_abs']:.4f} m, per segment:",
      {k: round(v["max_abs"], 4) for k, v in preview.metrics.items()})

# 4. The log (one row per control step) and a figure.
preview.write_csv(out / "quickstart_log.csv")
print("figure:", ot.plot_run(preview, out / "quickstart.png"))
