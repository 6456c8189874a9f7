"""Compiling the project's inner loops with Numba, or not.

:func:`compiled` is how :mod:`offset_tracking.geometry.kernels`,
:mod:`offset_tracking.estimation.kernels` and :mod:`offset_tracking.controllers.kernels` compile
their plain functions (through a :class:`Kernels` registry each): Numba's
``njit(cache=True, nogil=True)`` (compiled at the first call and cached on disk next to the
module), or the plain function itself with ``OFFSET_TRACKING_NO_JIT=1`` set or where Numba is
not installed.
"""

from __future__ import annotations

import os
import types
from typing import Callable, Mapping, MutableMapping

__all__ = ["compiled", "jit_enabled", "with_globals", "Kernels"]


def jit_enabled() -> bool:
    """Whether :func:`compiled` compiles: Numba importable and ``OFFSET_TRACKING_NO_JIT`` not set."""
    if os.environ.get("OFFSET_TRACKING_NO_JIT"):
        return False
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def with_globals(function: Callable, replace: Mapping[str, object]) -> Callable:
    """A copy of ``function`` whose globals ``replace`` names differently (a compiled function
    calls other compiled functions, or an external symbol, by these names)."""
    return types.FunctionType(function.__code__, {**function.__globals__, **replace}, function.__name__,
                              function.__defaults__, function.__closure__)


def compiled(function: Callable) -> Callable:
    """``function`` compiled by Numba (``njit``, cached on disk; compiled in each process where
    the cache folder is not writable), or ``function`` itself when :func:`jit_enabled` is false.

    Parameters
    ----------
    function : callable
        A plain function of numbers and NumPy arrays that Numba's nopython mode compiles.

    Returns
    -------
    callable
    """
    if not jit_enabled():
        return function
    import numba

    try:
        return numba.njit(cache=True, nogil=True)(function)
    except RuntimeError:  # no writable cache folder
        return numba.njit(cache=False, nogil=True)(function)


class Kernels:
    """A module's kernels by name, each compiled (:func:`compiled`) at its first request and kept.

    Parameters
    ----------
    namespace : mapping
        The module's globals, where the plain functions are.
    names : tuple of str
        The kernels' names.
    calls : mapping, optional
        name → the names of the kernels it calls: compiled, it calls their compiled versions.
    prepare : mapping, optional
        name → a function of the plain function that returns what to compile instead (only when
        compiling; e.g. an external symbol bound by name).
    """

    def __init__(self, namespace: Mapping[str, object], names: tuple[str, ...],
                 calls: Mapping[str, tuple[str, ...]] | None = None,
                 prepare: Mapping[str, Callable[[Callable], Callable]] | None = None) -> None:
        self._namespace, self.names = namespace, names
        self._calls, self._prepare = dict(calls or {}), dict(prepare or {})
        self.compiled: MutableMapping[str, Callable] = {}

    def __call__(self, name: str) -> Callable:
        """The kernel ``name``: compiled at its first request (cached on disk by Numba), or the
        plain function when :func:`jit_enabled` is false; ValueError for a name not in ``names``.
        Each kernel module binds its registry as its ``kernel``."""
        function = self.compiled.get(name)
        if function is None:
            if name not in self.names:
                raise ValueError(f"no kernel {name!r}")
            function = self._namespace[name]
            if jit_enabled():
                if name in self._calls:
                    function = with_globals(function, {dep: self(dep) for dep in self._calls[name]})
                if name in self._prepare:
                    function = self._prepare[name](function)
            function = self.compiled[name] = compiled(function)
        return function
