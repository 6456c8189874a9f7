"""The public API's docstrings are numpydoc, and they document what each call takes and returns.

The public API is every name of ``offset_tracking.__all__`` (the lazy ones too; ``__version__`` and
data such as ``LAWS`` left out), a few names of the subpackages (:data:`EXTRA`), and the public
methods and properties each of those classes defines itself. ``numpydoc.validate`` must report
none of :data:`CODES` for any of them:

* GL08 no docstring;
* PR01 a parameter of the signature not documented; PR02 a documented parameter the signature
  does not have; PR10 ``name: type`` instead of ``name : type``;
* RT01 no Returns section on a function or method that returns something (properties are exempt).

What "the signature" is, where Python's differs from the one a caller uses:

* A parameter model (a :class:`~offset_tracking.parameters.Parameters`) documents its *fields* as its
  parameters. Its signature also has ``*args``, from ``Parameters.__init__``: the fields named in
  the model's ``positional``, which its docstring says in words (``VehicleGeometry(wheelbase,
  steering_limit)``). *Choice*: that ``*args`` is not asked for in the Parameters section.
* A constructor ``__init__(self, *args, **kwargs)`` that only passes them on with
  ``super().__init__(*args, **kwargs)`` (``OptimalPredictive``) is checked against the constructor it
  passes them to (the first one up the MRO that names its parameters): the class documents those.
* An enumeration's signature is ``Enum``'s functional API (``value, names, module, ...``), not
  anything the class defines: only its docstring (GL08) is checked, not its parameters.
* A dataclass documents its fields, the constructor's parameters, in a Parameters section.
"""

from __future__ import annotations

import enum
import functools
import importlib
import inspect

import pytest
from numpydoc.docscrape import get_doc_object
from numpydoc.validate import Validator, validate

import offset_tracking
from offset_tracking.parameters import Parameters

#: The codes that fail the test.
CODES = ("GL08", "PR01", "PR02", "PR10", "RT01")

#: Public names beyond ``offset_tracking.__all__`` (a class brings its own methods and properties).
EXTRA = (
    "offset_tracking.controllers.make_controller",
    "offset_tracking.controllers.default_params",
    "offset_tracking.controllers.parameter_reference",
    "offset_tracking.controllers.Observer",
    "offset_tracking.controllers.make_observation",
    "offset_tracking.scenario.Scenario",
    "offset_tracking.scenario.RunParts",
    "offset_tracking.plant.robot.Robot",
    "offset_tracking.plant.sensors.IMUParams",
    "offset_tracking.estimation.Estimator",
    "offset_tracking.estimation.EstimatorParams",
    "offset_tracking.estimation.Estimate",
    "offset_tracking.estimation.Predictor",
    "offset_tracking.estimation.carry_over",
)

#: Names of ``offset_tracking.__all__`` that are data, not functions or classes.
DATA = ("__version__", "LAWS")


def _load(qualified: str):
    module, _, attr = qualified.rpartition(".")
    try:
        return getattr(importlib.import_module(module), attr)
    except ModuleNotFoundError:  # a class's member: offset_tracking.Path.pose
        return getattr(_load(module), attr)


def _own_members(cls: type) -> list[str]:
    """Public methods and properties defined in ``cls`` itself (not inherited, not generated)."""
    names = []
    for name, attr in vars(cls).items():
        if name.startswith("_"):
            continue
        if isinstance(attr, (staticmethod, classmethod)):
            attr = attr.__func__
        if isinstance(attr, property):
            attr = attr.fget
        elif isinstance(attr, functools.cached_property):
            attr = attr.func
        if inspect.isfunction(attr) and attr.__qualname__ == f"{cls.__qualname__}.{name}":
            names.append(name)
    return names


def public_api() -> list[str]:
    """Qualified names of the public API, each object once (under the first name found)."""
    roots = [f"offset_tracking.{name}" for name in offset_tracking.__all__ if name not in DATA]
    names, seen = [], set()
    for qualified in [*roots, *EXTRA]:
        obj = _load(qualified)
        assert inspect.isclass(obj) or inspect.isfunction(obj), f"{qualified} is data: list it in DATA"
        members = [(f"{qualified}.{m}", vars(obj)[m]) for m in _own_members(obj)] if inspect.isclass(obj) else []
        for name, key in [(qualified, obj), *members]:
            if id(key) not in seen:
                seen.add(id(key))
                names.append(name)
    return names


def _passes_on_everything(init) -> bool:
    """``__init__(self, *args, **kwargs)`` whose body hands both to ``super().__init__``."""
    params = list(inspect.signature(init).parameters.values())[1:]
    kinds = [p.kind for p in params]
    if kinds != [inspect.Parameter.VAR_POSITIONAL, inspect.Parameter.VAR_KEYWORD]:
        return False
    return f"super().__init__(*{params[0].name}, **{params[1].name})" in inspect.getsource(init)


def _star(param: inspect.Parameter) -> str:
    if param.kind is inspect.Parameter.VAR_POSITIONAL:
        return f"*{param.name}"
    if param.kind is inspect.Parameter.VAR_KEYWORD:
        return f"**{param.name}"
    return param.name


class APIValidator(Validator):
    """numpydoc's validator, with the signature a caller uses (see the module docstring)."""

    def __init__(self, obj_name: str) -> None:
        super().__init__(get_doc_object(_load(obj_name)))

    @property
    def signature_parameters(self):
        obj = self.obj
        if not inspect.isclass(obj):
            return super().signature_parameters
        if issubclass(obj, enum.Enum):
            return ()
        if issubclass(obj, Parameters) and obj.__init__ is Parameters.__init__:
            return tuple(p for p in super().signature_parameters if p != "*args")
        inits = [vars(k)["__init__"] for k in obj.__mro__ if inspect.isfunction(vars(k).get("__init__"))]
        if inits and _passes_on_everything(inits[0]):
            target = next((i for i in inits if not _passes_on_everything(i)), None)
            if target is not None:
                return tuple(_star(p) for p in list(inspect.signature(target).parameters.values())[1:])
        return super().signature_parameters


API = public_api()


def test_the_api_list_covers_the_public_names():
    assert len(API) == len(set(API))
    for name in ("offset_tracking.compare", "offset_tracking.LocalFrame.to_local", "offset_tracking.Scenario.build",
                 "offset_tracking.RunParts.geometry", "offset_tracking.plant.robot.Robot.advance",
                 "offset_tracking.controllers.Observer.observe", "offset_tracking.Path.pose"):
        assert name in API


@pytest.mark.parametrize("name", API)
def test_docstring_is_numpydoc(name):
    result = validate(name, validator_cls=APIValidator)
    errors = [f"{code}: {message}" for code, message in result["errors"] if code in CODES]
    assert not errors, f"{name} ({result['file']}:{result['file_line']}):\n  " + "\n  ".join(errors)
