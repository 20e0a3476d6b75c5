"""Kernels written once that run as plain Python on short inputs and compiled by numba past
a threshold (issue #15, "an instant start").

Importing numba and loading a cached kernel costs about half a second of CPU, more than
decoding or coding a short FBA stream takes in plain Python. So a kernel is a plain
function marked :func:`kernel` (its module does not import numba), and its callers ask a
:class:`KernelSwitch` which version to call: the plain function while the process has done
less than the switch's ``threshold`` units of work through it, the numba-compiled one
(``cache=True``) from then on. Both versions run the same code, so their results are the
same bit for bit; kernels read array elements through ``int()`` so that plain Python
computes with Python integers, as the compiled code does with int64 (NumPy's own scalar
types would wrap around at the array's width). The thresholds and the measurements behind
them are in ``docs/benchmarks.md`` (start-up).

Compiled versions are made on first need: the kernel's module globals are copied and every
kernel in them (its own module's and imported ones) is swapped for its compiled version,
so that compiled kernels call compiled kernels, and :data:`COMPILED` (a constant to numba)
is True there: a kernel may take a faster form for either (the same result).
"""

from __future__ import annotations

import contextlib
import types
from collections.abc import Callable, Iterator
from typing import Any, TypeVar, cast

from mpeg4fa.errors import ParameterError

__all__ = ["COMPILED", "MODES", "KernelSwitch", "compiled", "forced", "kernel"]

F = TypeVar("F", bound=Callable[..., Any])

#: ``auto`` (by the switches' thresholds), or every kernel ``python`` / ``numba``.
MODES = ("auto", "python", "numba")

#: False in plain Python; the compiled kernels see True.
COMPILED = False

_OPTIONS: dict[Callable, dict[str, Any]] = {}  # plain kernel → numba.njit options
_COMPILED: dict[Callable, Callable] = {}
_mode = "auto"


def kernel(fn: F | None = None, *, inline: bool = False) -> Any:
    """Mark ``fn`` as a kernel (``@kernel`` or ``@kernel(inline=True)``: numba inlines it
    into the kernels that call it). The function itself is returned unchanged."""

    def mark(f: F) -> F:
        _OPTIONS[f] = {"cache": True, **({"inline": "always"} if inline else {})}
        return f

    return mark if fn is None else mark(fn)


def compiled(fn: F) -> F:
    """The numba-compiled version of kernel ``fn`` (numba is imported on the first call)."""
    if fn in _COMPILED:
        return cast(F, _COMPILED[fn])  # numba's dispatcher takes fn's arguments
    if fn not in _OPTIONS:
        raise ParameterError(f"{fn.__qualname__} is not a kernel")
    import numba

    namespace = dict(fn.__globals__, COMPILED=True)
    for f in [f for f in _OPTIONS if f.__globals__ is fn.__globals__]:
        twin = types.FunctionType(f.__code__, namespace, f.__name__, f.__defaults__,
                                  f.__closure__)
        _COMPILED[f] = numba.njit(**_OPTIONS[f])(twin)
    for name, value in namespace.items():
        if isinstance(value, types.FunctionType) and value in _OPTIONS:
            namespace[name] = compiled(value)
    return cast(F, _COMPILED[fn])


class KernelSwitch:
    """Chooses plain Python or numba for one family of kernels.

    ``threshold`` is the work (in the family's unit, e.g. arithmetic-coded symbols) that
    plain Python may do in this process; once it is spent the compiled kernels are used
    for good (numba's import is paid once, and every later call is fast).
    """

    def __init__(self, name: str, unit: str, threshold: int) -> None:
        self.name, self.unit, self.threshold = name, unit, threshold
        self.spent = 0
        self.switched = False

    def left(self) -> int:
        """Work plain Python may still do (0 once the compiled kernels are in use)."""
        if _mode != "auto":
            return 0 if _mode == "numba" else 1 << 62
        return 0 if self.switched else max(self.threshold - self.spent, 0)

    def pick(self, fn: F, work: int = 0) -> F:
        """The version of kernel ``fn`` to call for ``work`` more units (charged now; see
        :meth:`charge` for work known only afterwards)."""
        if work > self.left() or (work == 0 and not self.left()):
            self.switched = _mode == "auto"
            return compiled(fn)
        self.spent += work
        return fn

    def expect(self, work: int) -> None:
        """A job of ``work`` units starts: if it alone is more than plain Python may still
        do, use the compiled kernels from its first unit on (the import is paid anyway, and
        the plain-Python part would only add to it). Nothing is charged."""
        if work > self.left():
            self.switched = _mode == "auto"

    def charge(self, work: int) -> None:
        """Count ``work`` done by a plain-Python call whose size was known only after it."""
        self.spent += work


@contextlib.contextmanager
def forced(mode: str) -> Iterator[None]:
    """Run every kernel as ``mode`` (one of :data:`MODES`) inside the block: tests run both
    versions on the same input, benchmarks time them."""
    global _mode
    if mode not in MODES:
        raise ParameterError(f"kernel mode must be one of {', '.join(MODES)}")
    saved, _mode = _mode, mode
    try:
        yield
    finally:
        _mode = saved
