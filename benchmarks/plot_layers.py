"""Draw the package's layers (docs/img/layers.png) from the import contract in pyproject.toml and
the imports the code really makes (grimp, import-linter's graph): one row per layer, top to
bottom, its sibling subpackages side by side with their modules and lines of code, and an arrow
from each layer to every lower one it imports from, labelled with the number of imports.

Run from the repository root: ``python benchmarks/plot_layers.py`` (prints the counts too)."""

from __future__ import annotations

import sys
import textwrap
import tomllib
from pathlib import Path

import grimp
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import FancyBboxPatch  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "offset_tracking"


def layers() -> list[list[str]]:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    contract = next(c for c in config["tool"]["importlinter"]["contracts"] if c["type"] == "layers")
    return [[s.strip() for s in row.split("|")] for row in contract["layers"]]


def lines_of(module: str) -> int:
    base = ROOT / "src" / Path(*module.split("."))
    files = [base.with_suffix(".py")] if base.with_suffix(".py").exists() else sorted(base.rglob("*.py"))
    return sum(len(f.read_text(encoding="utf-8").splitlines()) for f in files)


def main(out: Path = ROOT / "docs" / "img" / "layers.png") -> None:
    sys.path.insert(0, str(ROOT / "src"))
    graph = grimp.build_graph(PACKAGE)
    rows = layers()
    owner = {}
    for r, row in enumerate(rows):
        for sibling in row:
            name = f"{PACKAGE}.{sibling}"
            for module in graph.modules:
                if module == name or module.startswith(name + "."):
                    owner[module] = (r, sibling)
    counts: dict[tuple[int, int], int] = {}
    for importer, (r, _) in owner.items():
        for imported in graph.find_modules_directly_imported_by(importer):
            if imported in owner and owner[imported][0] != r:
                key = (r, owner[imported][0])
                counts[key] = counts.get(key, 0) + 1
    fig, ax = plt.subplots(figsize=(12, 1.15 * len(rows) + 0.6))
    height, gap = 0.8, 0.45
    for r, row in enumerate(rows):
        y = (len(rows) - 1 - r) * (height + gap)
        width = 10.0 / len(row)
        for k, sibling in enumerate(row):
            x = k * width
            name = f"{PACKAGE}.{sibling}"
            subs = sorted({m.split(".")[2] for m in owner if m.startswith(name + ".") and m.count(".") >= 2})
            ax.add_patch(FancyBboxPatch((x + 0.08, y), width - 0.16, height, boxstyle="round,pad=0.02",
                                        fc="#dbe9f6" if r % 2 else "#fde7cf", ec="0.3"))
            ax.text(x + width / 2, y + height * 0.76, f"{sibling}  ({lines_of(name)} lines)", ha="center",
                    va="center", fontsize=10, weight="bold")
            if subs:
                wrapped = textwrap.fill(", ".join(subs), width=max(24, int(width * 13)))
                ax.text(x + width / 2, y + height * 0.34, wrapped, ha="center", va="center", fontsize=7.5)
        below = {low: n for (high, low), n in counts.items() if high == r}
        if below:
            text = ", ".join(f"{n} → {' | '.join(rows[low])}" for low, n in sorted(below.items()))
            ax.text(10.2, y + height / 2, textwrap.fill(f"imports: {text}", width=48), va="center", fontsize=7.5,
                    color="0.25")
            print(f"{' | '.join(row)}: {text}")
    for r in range(len(rows) - 1):
        y = (len(rows) - 1 - r) * (height + gap)
        ax.annotate("", xy=(5.0, y - gap + 0.04), xytext=(5.0, y - 0.02),
                    arrowprops=dict(arrowstyle="->", color="0.4"))
    ax.set_xlim(0, 14.2)
    ax.set_ylim(-0.2, len(rows) * (height + gap))
    ax.axis("off")
    ax.set_title("offset_tracking: each layer imports only from the layers below it; siblings (side by side) "
                 "never import each other", fontsize=10)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
