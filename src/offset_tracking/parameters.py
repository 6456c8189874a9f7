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

from pydantic import BaseModel, ConfigDict, ValidationError, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError

__all__ = ["Parameters", "parameter_table", "problem_lines"]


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
    if isinstance(value, float) and value.is_integer() and abs(value) < 1e15:
        return str(int(value))
    return f"{value:.6g}" if isinstance(value, float) else str(value)


def _shown(value: Any) -> str:
    """A value as a scenario file writes it (TOML booleans, numbers as they are)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value)


_PHRASES = {
    "greater_than": lambda c: f"must be > {_number(c['gt'])}",
    "greater_than_equal": lambda c: f"must be ≥ {_number(c['ge'])}",
    "less_than": lambda c: f"must be < {_number(c['lt'])}",
    "less_than_equal": lambda c: f"must be ≤ {_number(c['le'])}",
    "finite_number": lambda c: "must be finite",
    "float_parsing": lambda c: "must be a number",
    "float_type": lambda c: "must be a number",
    "int_parsing": lambda c: "must be a whole number",
    "int_type": lambda c: "must be a whole number",
    "int_from_float": lambda c: "must be a whole number",
    "bool_parsing": lambda c: "must be true or false",
    "bool_type": lambda c: "must be true or false",
    "string_type": lambda c: "must be text",
    "enum": lambda c: f"must be {c['expected']}",
    "literal_error": lambda c: f"must be {c['expected']}",
    "string_pattern_mismatch": lambda c: f"must match the pattern {c['pattern']}",
    "dict_type": lambda c: "must be a table",
    "model_type": lambda c: "must be a table",
    "model_attributes_type": lambda c: "must be a table",
    "list_type": lambda c: "must be a list",
    "tuple_type": lambda c: "must be a list",
    "too_short": lambda c: f"must have at least {c['min_length']} item(s)",
    "too_long": lambda c: f"must have at most {c['max_length']} item(s)",
    "missing": lambda c: "missing required field",
    "extra_forbidden": lambda c: "unknown field (check its spelling)",
    "union_tag_invalid": lambda c: f"unknown {c['discriminator'].strip(chr(39))} {c['tag']!r}; one of "
                                   f"{c['expected_tags']}",
    "union_tag_not_found": lambda c: "missing required field",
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
    phrase = _PHRASES.get(err["type"])
    try:
        msg = phrase(err.get("ctx", {})) if phrase else err["msg"]
    except (KeyError, TypeError, AttributeError):  # already phrased (a re-raised error has no context)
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
