"""The one parameter model every component uses, in code and in scenario files alike.

A component's parameters (the vehicle's geometry, the implement point, the steering actuator,
the GNSS receiver, the ground's sideslip, every law's gains) are a :class:`Parameters` model:
immutable, validated on construction with the unit and the range of each field in its
description, unknown fields refused. The scenario schema (:mod:`offset_tracking.scenario`) is
built from these same models, so a range cannot differ between the file and the code.

A model may name a few leading fields as positional (``VehicleGeometry(1.5, 0.6)``) and may
carry *presets*: ``preset = "NAME"`` fills the fields not given from a table of typical values
(given fields win).

Every model is strict about types (pydantic's strict mode): a boolean is not a number
(``wheelbase = true`` is refused, not read as 1), text is neither a number nor a boolean
(``"1.5"``, ``"yes"``), a number is not a boolean, and a number must be finite; an integer is a
number. :func:`problem_lines` phrases the problems of
a :class:`pydantic.ValidationError` for people ("must be finite", "must be > 0 (got -1)"), one line
per offending field.
"""

from __future__ import annotations

from typing import Any, ClassVar, Mapping, Sequence

from pydantic import BaseModel, ConfigDict, ValidationError, ValidationInfo, field_validator, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError

__all__ = ["Parameters", "parameter_table", "problem_lines", "step_count", "step_count_validator"]


class Parameters(BaseModel):
    """Base of every parameter model: frozen, strict about unknown fields, finite numbers only.

    Class attributes a model may set:

    ``positional``
        names of the fields that may be given by position, in order.
    ``presets`` and ``preset_field``
        the table of presets (name → field values) and the name of the field that selects one
        (``"preset"`` by default); the preset's values fill the fields not given.
    """

    # strict: no guessing of types (a boolean is not 1, "1.5" is not a number, "yes" is not true); an
    # integer is still a number. A field that takes a list for a tuple says ``Field(strict=False)``.
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)

    positional: ClassVar[tuple[str, ...]] = ()
    presets: ClassVar[Mapping[str, Mapping[str, Any]]] = {}
    preset_field: ClassVar[str] = "preset"

    def __init__(self, *args: Any, **data: Any) -> None:
        if args:
            if len(args) > len(self.positional):
                raise TypeError(f"{type(self).__name__} takes at most {len(self.positional)} positional "
                                f"argument(s) ({', '.join(self.positional) or 'none'}), got {len(args)}")
            for name, value in zip(self.positional, args):
                if name in data:
                    raise TypeError(f"{type(self).__name__}: {name} given by position and by name")
                data[name] = value
        try:
            super().__init__(**data)
        except ValidationError as exc:  # the same errors, phrased as problem_lines phrases them
            raise _phrased(exc) from None

    @model_validator(mode="before")
    @classmethod
    def _fill_from_preset(cls, data: Any) -> Any:
        if not cls.presets or not isinstance(data, Mapping):
            return data
        name = data.get(cls.preset_field)
        if not isinstance(name, str) or name not in cls.presets:
            return data  # an unknown name (or not a name) is refused by the field's own Literal type
        return {**cls.presets[name], **{k: v for k, v in data.items() if v is not None}}

    def replace(self, **changes: Any) -> "Parameters":
        """A copy with some fields changed, validated again."""
        return type(self).model_validate({**self.model_dump(), **changes})


def step_count(span: float, step: float, names: tuple[str, str], unit: str, what: str, least: int,
               most: int) -> int:
    """round(span / step), the number of steps a parameter model's span holds, refused outside
    [least, most] with a message naming both fields (a validator's ``ValueError``).

    Parameters
    ----------
    span, step : float
        The span (a horizon) and its step, > 0.
    names : tuple of str
        The two fields' names, for the message.
    unit : str
        The step's unit ("m", "s").
    what : str
        What the steps are called ("horizon points").
    least, most : int
        The bounds.

    Returns
    -------
    int
        The number of steps.

    Raises
    ------
    ValueError
        Outside the bounds.
    """
    n = round(span / step)
    if not least <= n <= most:
        fix = (f"give a larger {names[1]}" if n > most else
               f"{names[1]} must be at most about {names[0]}" + (f" / {least}" if least > 1 else ""))
        raise ValueError(f"{step:g} {unit} gives round({names[0]} / {names[1]}) = {n} {what}, "
                         f"{'more than ' + str(most) if n > most else 'fewer than ' + str(least)}: {fix}")
    return n


def step_count_validator(step_field: str, span_field: str, unit: str, what: str, least: int, most: int) -> Any:
    """A field validator of ``step_field`` (declared after ``span_field``) that bounds
    round(span / step) by :func:`step_count`; assign it in a model's body.

    Parameters
    ----------
    step_field, span_field : str
        The step's field (validated) and the span's (validated before it).
    unit : str
        The step's unit.
    what : str
        What the steps are called.
    least, most : int
        The bounds.

    Returns
    -------
    Any
        The validator (a pydantic decorator proxy).
    """
    def check(cls: type, step: float, info: ValidationInfo) -> float:
        span = info.data.get(span_field)
        if span is not None:  # else refused itself
            step_count(span, step, (span_field, step_field), unit, what, least, most)
        return step

    return field_validator(step_field)(classmethod(check))


def parameter_table(model: type[BaseModel], skip: tuple[str, ...] = ()) -> list[tuple[str, Any, str, str]]:
    """(name, default, description, range) of each field of ``model`` (for generated docs)."""
    bounds = {"gt": ">", "ge": "≥", "lt": "<", "le": "≤"}
    rows = []
    for name, field in model.model_fields.items():
        if name in skip:
            continue
        rng = [f"{sym} {getattr(c, key):g}" for c in field.metadata for key, sym in bounds.items()
               if getattr(c, key, None) is not None]
        rows.append((name, field.default, field.description or "", ", ".join(rng)))
    return rows


# ---- messages ---------------------------------------------------------------------------------------

def _number(value: Any) -> str:
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, float) and value.is_integer() and abs(value) < 1e15:
        return str(int(value))
    return f"{value:.6g}" if isinstance(value, float) else str(value)


def _shown(value: Any) -> str:
    """A value as a scenario file writes it (TOML booleans, numbers as they are)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value)


#: Our words for pydantic's error types; ``{...}`` are the error's context (its bounds, choices).
_PHRASES = {
    "greater_than": "must be > {gt}", "greater_than_equal": "must be ≥ {ge}",
    "less_than": "must be < {lt}", "less_than_equal": "must be ≤ {le}",
    "finite_number": "must be finite", "float_parsing": "must be a number", "float_type": "must be a number",
    "int_parsing": "must be a whole number", "int_type": "must be a whole number",
    "int_from_float": "must be a whole number", "bool_parsing": "must be true or false",
    "bool_type": "must be true or false", "string_type": "must be text", "enum": "must be {expected}",
    "literal_error": "must be {expected}", "string_pattern_mismatch": "must match the pattern {pattern}",
    "dict_type": "must be a table", "model_type": "must be a table", "model_attributes_type": "must be a table",
    "list_type": "must be a list", "tuple_type": "must be a list",
    "too_short": "must have at least {min_length} item(s)", "too_long": "must have at most {max_length} item(s)",
    "missing": "missing required field", "extra_forbidden": "unknown field (check its spelling)",
    "union_tag_invalid": "unknown {discriminator} '{tag}'; one of {expected_tags}",
    "union_tag_not_found": "missing required field",
}


_TYPE_ERRORS = ("float_type", "float_parsing", "int_type", "int_parsing", "bool_type", "bool_parsing", "string_type")


def problem_lines(exc: ValidationError, skip: Sequence[Any] = ()) -> list[str]:
    """One ``"field: problem (got value)"`` line per error of ``exc``, phrased for people.

    Parameters
    ----------
    exc : pydantic.ValidationError
        The errors of a model's validation.
    skip : sequence, default ()
        Parts of an error's location left out of the field name (the tags pydantic adds for the
        member of a tagged union).

    Returns
    -------
    list of str
        ``"path.segments[1].radius: must be > 0 (got -15)"``, ``"vehicle.wheelbase: must be a
        number, not a boolean (got true)"``, ``"implement.longitudinal: missing required field"``.
    """
    lines = []
    for err in exc.errors():
        parts = [part for part in err["loc"] if part not in skip]
        loc = "".join(f"[{part}]" if isinstance(part, int) else f".{part}" for part in parts).lstrip(".")
        if err["type"] in ("union_tag_invalid", "union_tag_not_found"):
            loc += "." + str(err.get("ctx", {}).get("discriminator", "")).strip("'")
        loc = loc.lstrip(".") or "(top level)"
        got = err.get("input")
        hidden = err["type"] in ("missing", "extra_forbidden", "union_tag_invalid", "union_tag_not_found",
                                 "value_error")  # a validator's own message says what it was given
        shown = "" if hidden or isinstance(got, dict) else f" (got {_shown(got)})"
        lines.append(f"{loc}: {_message(err)}{shown}")
    return lines


def _message(err: Mapping[str, Any]) -> str:
    """The problem of one pydantic error, phrased for people (without the value given)."""
    context = {k: _number(v) if isinstance(v, (int, float)) else str(v) for k, v in (err.get("ctx") or {}).items()}
    if "discriminator" in context:
        context["discriminator"] = context["discriminator"].strip("'")
    try:
        msg = _PHRASES[err["type"]].format(**context)
    except (KeyError, IndexError, ValueError):  # no phrase, or already phrased (a re-raised error)
        msg = err["msg"]
    for prefix in ("Value error, ", "Assertion failed, "):
        msg = msg.removeprefix(prefix)
    got = err.get("input")
    if err["type"] in _TYPE_ERRORS and not msg.endswith(("not a boolean", "not text")):  # what was given instead
        if isinstance(got, bool):
            msg += ", not a boolean"
        elif isinstance(got, str) and err["type"] != "string_type":
            msg += ", not text"
    return msg


def _phrased(exc: ValidationError) -> ValidationError:
    """``exc`` with each error's message phrased by :func:`_message` (same types, places, inputs)."""
    details = [InitErrorDetails(type=PydanticCustomError(err["type"], _message(err).replace("{", "{{").replace("}", "}}"),
                                                         err.get("ctx")),
                                loc=err["loc"], input=err.get("input")) for err in exc.errors()]
    return ValidationError.from_exception_data(exc.title, details)
