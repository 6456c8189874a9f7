"""Scenario files on disk and the built-in library (``offset-tracking scenario list``)."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path as FilePath

from ..io.tables import read_text
from .schema import Scenario, ScenarioError

__all__ = ["load_scenario", "builtin_scenarios", "builtin_scenario_text"]


def _library():
    return resources.files("offset_tracking.scenario") / "library"


def load_scenario(file: str | FilePath) -> Scenario:
    """Read and validate a scenario TOML file, or the name of a built-in scenario.

    Parameters
    ----------
    file : str or pathlib.Path
        A TOML file; a name of :func:`builtin_scenarios` when no such file exists.

    Returns
    -------
    Scenario
        The validated scenario; its relative file names refer to the file's folder (the library's
        for a built-in one).

    Raises
    ------
    ScenarioError
        When the file cannot be read, is not TOML, or names bad fields (each one named).
    """
    file = FilePath(file)
    if not file.exists() and str(file) in builtin_scenarios():  # a name (which may hold dots: "uturn_v0.5")
        folder = FilePath(str(_library()))
        return Scenario.from_dict(tomllib.loads(builtin_scenario_text(str(file))), base_dir=folder, source=str(file))
    if not file.exists():
        raise ScenarioError(f"cannot read scenario {file}: no such file, and no built-in scenario of that name "
                            "(offset-tracking scenario list)")
    if file.is_dir():
        raise ScenarioError(f"cannot read scenario {file}: a folder, not a TOML file")
    text = read_text(file, ScenarioError)  # binary, UTF-16 or not UTF-8: refused, naming the line
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{file}: not valid TOML: {exc}") from None
    return Scenario.from_dict(data, base_dir=str(file.parent), source=str(file))


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped with the package.

    Returns
    -------
    list of str
        The names, sorted (each usable with :func:`load_scenario`).
    """
    return sorted(p.name[:-5] for p in _library().iterdir() if p.name.endswith(".toml"))


def builtin_scenario_text(name: str) -> str:
    """The TOML text of a built-in scenario."""
    if name not in builtin_scenarios():
        raise ScenarioError(f"no built-in scenario {name!r}; there are: {', '.join(builtin_scenarios())}")
    return (_library() / f"{name}.toml").read_text(encoding="utf-8")
