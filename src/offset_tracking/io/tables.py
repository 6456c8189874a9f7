"""Tables in and out: the CSV dialect every reader shares, the run log's columns, and tidy tables.

The dialect (paths, logs): ``#`` comment lines and blank lines are skipped, lines are numbered
1-based in the file; the delimiter is the first of tab, ``;``, ``,`` found in the first kept line
(none: white space); with ``;`` a decimal comma is accepted (when the first data lines have one);
quoted fields may span lines (a row is numbered by its first line).
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path as FilePath
from typing import Any, Mapping, Sequence

import numpy as np

__all__ = ["IMPLEMENT_LOG_COLUMNS", "LOG_COLUMNS", "Delimited", "read_text", "split_delimited", "write_log_csv", "read_log_columns",
           "write_table", "read_table", "parse_number", "json_ready", "json_text"]

#: Columns of the simulator's run log, with units.
LOG_COLUMNS = {
    "t": "s, time",
    "s": "m, arc length of the rear axle's foot point",
    "x": "m, rear-axle centre, world x (east)",
    "y": "m, rear-axle centre, world y (north)",
    "heading": "rad, robot heading, CCW from +x",
    "steering_command": "rad, commanded steering angle",
    "steering_actual": "rad, actual steering angle",
    "lateral_error": "m, y: signed distance of the rear axle to the path, left-positive",
    "heading_error": "rad, θ̃ = wrap(θ − θ_Γ(s))",
    "implement_error": "m, e_I: exact signed distance of the implement to the path",
    "implement_s": "m, arc length of the implement's foot point",
    "implement_x": "m, implement, world x",
    "implement_y": "m, implement, world y",
    "implement_error_measured": "m, e_I as the controller computed it from the measured pose",
    "steering_measured": "rad, δ_m: the encoder's reading",
    "rear_slip": "rad, β_R of the plant",
    "front_slip": "rad, β_F of the plant",
    "measurement_age": "s, age of the GNSS fix the controller used",
    "status": "controller status of the step",
}

#: The columns of an implement that moves (towed, or on a side-shift), after :data:`LOG_COLUMNS`
#: in the logs of such runs (NaN where the implement has no such part).
IMPLEMENT_LOG_COLUMNS = {
    "hitch_angle": "rad, ψ = θ − θ_2 of a towed implement (true)",
    "hitch_angle_measured": "rad, ψ as the hitch-angle sensor read it",
    "implement_heading": "rad, θ_2: the towed implement's heading, CCW from +x",
    "shift_position": "m, the side-shift's position σ (true, + left)",
    "shift_measured": "m, σ as its sensor read it",
    "shift_command": "m, the side-shift command",
}

#: Text columns of a tidy table (the others are read back as numbers where they are numbers).
_TEXT_COLUMNS = ("law", "termination", "segment")


def read_text(file: str | FilePath, error: type[Exception] = ValueError, strict: bool = True) -> str:
    """The text of ``file``: UTF-8, a byte-order mark dropped.

    Parameters
    ----------
    file : str or pathlib.Path
        The file.
    error : type of Exception, default ValueError
        Raised (naming the file, and the line of a byte that is not UTF-8) for a file that cannot
        be read, is binary, is UTF-16 or, with ``strict``, is not UTF-8.
    strict : bool, default True
        False: bytes that are not UTF-8 are replaced (U+FFFD) rather than refused, for formats
        whose reader skips and counts a garbled line (NMEA logs).

    Returns
    -------
    str
        The text.
    """
    file = FilePath(file)
    try:
        data = file.read_bytes()
    except OSError as exc:
        raise error(f"{file}: cannot read: {exc.strerror}") from None
    if data[:2] in (b"\xff\xfe", b"\xfe\xff"):
        raise error(f"{file}: UTF-16 text; save it as UTF-8")
    if b"\x00" in data[:4096]:
        raise error(f"{file}: a binary file, not text")
    try:
        return data.decode("utf-8-sig", errors="strict" if strict else "replace")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise error(f"{file}: line {line}: not UTF-8 text (byte 0x{data[exc.start]:02x}); save it as UTF-8") from None


@dataclass
class Delimited:
    """A delimited text split into rows: ``rows`` are (line number, fields) of the kept lines,
    ``delimiter`` is None for white space, ``decimal_comma`` whether numbers use a comma."""

    rows: list[tuple[int, list[str]]]
    delimiter: str | None
    decimal_comma: bool


def split_delimited(text: str) -> Delimited:
    """Split ``text`` with the project's CSV dialect (see the module docstring)."""
    kept = [(no, line) for no, line in enumerate(text.splitlines(), 1)
            if line.strip() and not line.lstrip().startswith("#")]
    if not kept:
        return Delimited([], None, False)
    delimiter = next((d for d in ("\t", ";", ",") if d in kept[0][1]), None)
    if delimiter is None:
        return Delimited([(no, line.split()) for no, line in kept], None, False)
    rows, start = [], 0
    reader = csv.reader((line for _, line in kept), delimiter=delimiter)
    for fields in reader:  # a quoted field may span lines: a row is numbered by its first line
        rows.append((kept[start][0], fields))
        start = reader.line_num
    decimal_comma = delimiter == ";" and any("," in f for _, fields in rows[1:6] for f in fields)
    return Delimited(rows, delimiter, decimal_comma)


def parse_number(text: str) -> Any:
    """A cell (or a command-line value) back to an int, a float or a boolean (``true`` / ``false``)
    where it is one, else the text as it is."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    return text


def write_log_csv(log: Mapping[str, np.ndarray], file: str | FilePath, columns: Sequence[str] | None = None) -> None:
    """Write a run log (one row per step; ``columns`` default: :data:`LOG_COLUMNS`) as CSV, floats
    in full precision, text (``status``) as is, creating the folder."""
    file = FilePath(file)
    file.parent.mkdir(parents=True, exist_ok=True)
    cols = list(LOG_COLUMNS) if columns is None else list(columns)
    with file.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(cols)
        for i in range(len(log["t"])):
            writer.writerow([v if isinstance(v := log[c][i], str) else repr(float(v)) for c in cols])


def read_log_columns(file: str | FilePath) -> dict[str, np.ndarray]:
    """Read a log written by :func:`write_log_csv` back as its columns (``status`` as text; the
    :data:`IMPLEMENT_LOG_COLUMNS` too when the file has them)."""
    with FilePath(file).open(newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        rows = list(reader)
        header = reader.fieldnames or []
    columns = [*LOG_COLUMNS, *(c for c in IMPLEMENT_LOG_COLUMNS if c in header)]
    return {c: np.array([r[c] for r in rows], dtype=object if c == "status" else float) for c in columns}


def write_table(file: str | FilePath, rows: Sequence[Mapping[str, Any]],
                columns: Sequence[str] | None = None) -> FilePath:
    """Write ``rows`` as CSV with a header (``columns``, default: every key of the rows in order of
    appearance; a missing value is written empty), creating the folder; :func:`read_table` reads it."""
    file = FilePath(file)
    file.parent.mkdir(parents=True, exist_ok=True)
    columns = list(columns) if columns is not None else list(dict.fromkeys(k for r in rows for k in r))
    with file.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns, restval="")
        writer.writeheader()
        writer.writerows(rows)
    return file


def read_table(file: str | FilePath) -> list[dict]:
    """Read a table written by :func:`write_table` (numbers back as numbers; the law, termination
    and segment columns as text)."""
    with FilePath(file).open(newline="", encoding="utf-8") as fh:
        return [{k: parse_number(v) if k not in _TEXT_COLUMNS else v for k, v in row.items()}
                for row in csv.DictReader(fh)]


def json_ready(value: Any) -> Any:
    """``value`` with every NaN or infinite float (also in NumPy scalars and arrays, dicts, lists and
    tuples) replaced by None, so that it is valid JSON (``null``): a metric of a segment the run
    never reached, a ratio with no reference."""
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def json_text(value: Any, indent: int | None = 2) -> str:
    """JSON of ``value`` with non-finite numbers as ``null`` (:func:`json_ready`), never ``NaN``."""
    return json.dumps(json_ready(value), indent=indent, allow_nan=False)