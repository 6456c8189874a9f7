"""The runnable examples in examples/ run, and do what they say."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).resolve().parents[1] / "examples").glob("*.py"))
#: files each example writes into the folder it is given
WRITES = {"quickstart": ("quickstart_log.csv", "quickstart.png")}


@pytest.mark.parametrize("example", EXAMPLES, ids=[e.stem for e in EXAMPLES])
def test_example_runs(example, tmp_path):
    out = subprocess.run([sys.executable, str(example), str(tmp_path)], capture_output=True, text=True,
                         timeout=300, env={**os.environ, "MPLBACKEND": "Agg"}, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip()
    for name in WRITES.get(example.stem, ()):
        assert (tmp_path / name).stat().st_size > 1000, name


def test_the_readme_python_quick_start_runs(tmp_path):
    """The README's Python quick start, as written, runs and writes what it says."""
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    section = readme.split("## Python quick start", 1)[1]
    code = section.split("```python", 1)[1].split("```", 1)[0]
    (tmp_path / "out").mkdir()
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                         env={**os.environ, "MPLBACKEND": "Agg"}, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("end ")
    assert (tmp_path / "out" / "run.csv").exists() and (tmp_path / "out" / "run.png").exists()


def test_the_readme_error_example_is_what_the_command_prints(monkeypatch):
    """The README's example of a refused scenario is the output of the command it names."""
    from typer.testing import CliRunner

    from offset_tracking.cli import app

    root = Path(__file__).resolve().parents[1]
    readme = (root / "README.md").read_text(encoding="utf-8")
    import re

    command = re.search(r"`offset-tracking\s+([^`]*broken\.toml)`", readme).group(1).split()
    shown = readme.split("```text\nerror: examples/broken.toml", 1)[1].split("```", 1)[0]
    monkeypatch.chdir(root)
    result = CliRunner().invoke(app, command)
    assert result.exit_code == 2
    assert result.output.strip() == ("error: examples/broken.toml" + shown).strip()


def test_the_readme_quotes_one_set_of_tuned_backstepping_gains_the_libraries():
    """The README once gave two different tuned backstepping gains: every tuned k_y, k_θ it quotes
    is path1_rear_field's."""
    import re

    from offset_tracking.scenario import load_scenario

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    tuned = next(p for p in load_scenario("path1_rear_field").alternatives if p.law == "backstepping")
    quoted = re.findall(r"k_y ([0-9.]+), k_θ ([0-9.]+)", readme)
    assert len(quoted) >= 2 and "k_θ ≈" not in readme
    for k_y, k_theta in quoted:
        if (float(k_y), float(k_theta)) in ((0.2, 0.6), (0.1, 0.5)):  # the paper's gains, not tuned
            continue
        assert (float(k_y), float(k_theta)) == (tuned.lateral_gain, tuned.heading_gain)
