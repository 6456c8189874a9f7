"""The one parameter model every component uses, in code and in scenario files alike.

A component's parameters (the vehicle's geometry, the implement point, the steering actuator,
the GNSS receiver, the ground's sideslip, every law's gains) are a :class:`Parameters` model:
immutable, validated on construction with the unit and the range of each field in its
description, unknown fields refused. The scenario schema (:mod:`offset_tracking.scenario`) is
built from these same models, so a range cannot differ between the file and the code.

A model may name a few leading fields as positional (``VehicleGeometry(1.5, 0.6)``) and may
carry *presets*: ``preset = "NAME"`` fills the fields not given from a table of typical values
(given fields win).
"""

from __future__ import annotations

from typing import Any, ClassVar, Mapping

from pydantic import BaseModel, ConfigDict, model_validator

__all__ = ["Parameters", "parameter_table"]


class Parameters(BaseModel):
    """Base of every parameter model: frozen, strict about unknown fields, finite numbers only.

    Class attributes a model may set:

    ``positional``
        names of the fields that may be given by position, in order.
    ``presets`` and ``preset_field``
        the table of presets (name → field values) and the name of the field that selects one
        (``"preset"`` by default); the preset's values fill the fields not given.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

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
        super().__init__(**data)

    @model_validator(mode="before")
    @classmethod
    def _fill_from_preset(cls, data: Any) -> Any:
        if not cls.presets or not isinstance(data, Mapping):
            return data
        name = data.get(cls.preset_field)
        if name is None or name not in cls.presets:
            return data  # an unknown name is refused by the field's own Literal type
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
