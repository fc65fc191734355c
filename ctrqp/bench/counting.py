"""Floating-point operation counts of the numba kernels (for ``ctrqp bench flops``).

A kernel's flops are counted by running it again as plain Python (each njit function's
``py_func``, every kernel it calls swapped for its own ``py_func``) on the same inputs with
every float replaced by a :class:`Counted`, a float whose ``+ - * /`` and ``sqrt`` add one to a
tally (``sin``, ``cos``, ``atan``, ``atan2``, ``hypot`` are tallied apart, as special
functions; negation, ``abs`` and comparisons are free). What is counted is the arithmetic the
kernel's source executes, zero terms included -- the machine executes them too -- and the
replay's results are checked against the compiled call's (:func:`count`), so a count belongs
to the computation that was timed.

Linear algebra inside a kernel is done by LAPACK on the floats and charged LAPACK's counts:
:func:`numpy.linalg.solve` the LU's ``2 n^3 / 3 - n^2 / 2 - n / 6`` plus ``(2 n^2 - n) k`` for
``k`` right-hand sides, :func:`numpy.linalg.eigvalsh` the reduction's ``4 n^3 / 3``. Complex
arithmetic is not counted (the only complex kernel code, the phase of ``det(X + iP)`` in the
Jacobi test, factorises ``(n + 2)``-square matrices: a few hundred flops per grid node).

:func:`record` lists the kernel calls a library call makes from Python (a solve, a
derivative pass): those are the passes whose rates :func:`ctrqp.bench.flops.bench_flops`
reports, next to the whole library call's rate (Python included).
"""

from __future__ import annotations

import contextlib
import math
import operator
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np
from numba.core.registry import CPUDispatcher

__all__ = ["REPLAY_RTOL", "Counted", "KernelCall", "ReplayMismatch", "count", "counted_array",
           "counting", "record", "tally", "time_call"]

_TALLY = {"flop": 0, "special": 0, "rhs": 0}


def tally() -> dict[str, int]:
    """The counts so far: ``flop``, ``special`` (sin, cos, atan, atan2, hypot calls) and ``rhs``
    (right-hand-side evaluations of the Cosserat core)."""
    return dict(_TALLY)


def _reset() -> None:
    for key in _TALLY:
        _TALLY[key] = 0


def _operator(op: Callable, array_op: Callable, counts: bool = True):
    """A binary operator from ``float``'s own ``op`` (no dispatch back to :class:`Counted`),
    adding one flop where ``counts`` (comparisons are free); with an array operand,
    ``array_op`` element by element."""

    def apply(a, b):
        if isinstance(b, np.ndarray):
            return array_op(np.asarray(a, dtype=object), b.astype(object))
        if not counts:
            return op(a, b)
        if isinstance(b, np.integer):
            b = int(b)
        r = op(a, b)
        if r is NotImplemented:
            return r
        _TALLY["flop"] += 1
        return Counted(r)

    return apply


def _reflected(op: Callable) -> Callable:
    return lambda a, b: op(b, a)


class Counted(float):
    """A float whose arithmetic is tallied (see the module notes)."""

    __slots__ = ()
    __array_ufunc__ = None  # numpy scalars defer to the reflected operators below

    __add__ = _operator(float.__add__, operator.add)
    __radd__ = _operator(float.__radd__, _reflected(operator.add))
    __sub__ = _operator(float.__sub__, operator.sub)
    __rsub__ = _operator(float.__rsub__, _reflected(operator.sub))
    __mul__ = _operator(float.__mul__, operator.mul)
    __rmul__ = _operator(float.__rmul__, _reflected(operator.mul))
    __truediv__ = _operator(float.__truediv__, operator.truediv)
    __rtruediv__ = _operator(float.__rtruediv__, _reflected(operator.truediv))
    __pow__ = _operator(float.__pow__, operator.pow)
    __lt__ = _operator(float.__lt__, operator.lt, counts=False)
    __le__ = _operator(float.__le__, operator.le, counts=False)
    __gt__ = _operator(float.__gt__, operator.gt, counts=False)
    __ge__ = _operator(float.__ge__, operator.ge, counts=False)
    __eq__ = _operator(float.__eq__, operator.eq, counts=False)
    __ne__ = _operator(float.__ne__, operator.ne, counts=False)
    __hash__ = float.__hash__

    def __neg__(self) -> Counted:
        return Counted(-float(self))

    def __abs__(self) -> Counted:
        return Counted(abs(float(self)))


def _special(fn: Callable, flop: bool = False) -> Callable:
    def counted(*args):
        _TALLY["flop" if flop else "special"] += 1
        return Counted(fn(*(float(a) for a in args)))

    return counted


class _Math:
    """``math`` for the replay: counted ``sqrt`` and special functions."""

    sqrt = staticmethod(_special(math.sqrt, flop=True))
    sin = staticmethod(_special(math.sin))
    cos = staticmethod(_special(math.cos))
    atan = staticmethod(_special(math.atan))
    hypot = staticmethod(_special(math.hypot))
    atan2 = staticmethod(_special(math.atan2))
    FREE = ("ceil", "floor", "isfinite", "isnan", "isinf", "copysign")

    def __getattr__(self, name: str):
        value = getattr(math, name)
        if callable(value) and name not in self.FREE:
            raise NotImplementedError(f"math.{name} is not counted (bench flops)")
        return value


def counted_array(a):
    """``a`` with its floats as :class:`Counted` (an object array); other values unchanged."""
    if isinstance(a, np.ndarray) and a.dtype.kind == "f":
        out = np.empty(a.shape, dtype=object)
        out.flat[:] = [Counted(v) for v in a.flat]
        return out
    if isinstance(a, float):
        return Counted(a)
    if isinstance(a, tuple):
        return tuple(counted_array(v) for v in a)
    return a


def _floats(dtype) -> bool:
    return dtype is None or np.dtype(dtype).kind == "f"


def _lu_flops(n: int, k: int) -> int:
    """LAPACK's counts: ``getrf`` ``2 n^3 / 3 - n^2 / 2 - n / 6``, ``getrs`` ``(2 n^2 - n) k``."""
    return n * (4 * n + 1) * (n - 1) // 6 + (2 * n * n - n) * k


class _Linalg:
    """``numpy.linalg`` for the replay, by LAPACK on the floats: ``solve`` and ``det`` charged
    the LU count, ``eigvalsh`` ``4 n^3 / 3`` (the tridiagonal reduction; its ``O(n^2)``
    iterations free)."""

    @staticmethod
    def solve(a, b):
        af = np.asarray(a, dtype=float)
        bf = np.asarray(b, dtype=float)
        n = af.shape[0]
        _TALLY["flop"] += _lu_flops(n, 1 if bf.ndim == 1 else bf.shape[1])
        return counted_array(np.linalg.solve(af, bf))

    @staticmethod
    def det(a):
        af = np.asarray(a, dtype=float)
        n = af.shape[0]
        _TALLY["flop"] += _lu_flops(n, 0) + max(n - 1, 0)
        return Counted(np.linalg.det(af))

    @staticmethod
    def eigvalsh(a):
        af = np.asarray(a, dtype=float)
        _TALLY["flop"] += 4 * af.shape[-1] ** 3 // 3
        return counted_array(np.linalg.eigvalsh(af))

    def __getattr__(self, name: str):
        raise NotImplementedError(f"numpy.linalg.{name} is not counted (bench flops)")


def _constructor(make: Callable, fill: float) -> Callable:
    """``make(shape, dtype)`` (``numpy.empty``, ``zeros``, ``ones``), float arrays born as
    object arrays of ``Counted(fill)``."""

    def create(shape, dtype=None):
        return np.full(shape, Counted(fill), dtype=object) if _floats(dtype) else make(
            shape, dtype)

    return create


class _Numpy:
    """``numpy`` for the replay: float arrays are born as :class:`Counted` object arrays."""

    linalg = _Linalg()

    empty = staticmethod(_constructor(np.empty, 0.0))
    zeros = staticmethod(_constructor(np.zeros, 0.0))
    ones = staticmethod(_constructor(np.ones, 1.0))

    @staticmethod
    def full(shape, value, dtype=None):
        if _floats(dtype) and isinstance(value, float):
            return np.full(shape, Counted(value), dtype=object)
        return np.full(shape, value, dtype)

    @staticmethod
    def ceil(a):
        return np.ceil(float(a))

    @staticmethod
    def abs(a):
        return np.abs(a) if isinstance(a, np.ndarray) else abs(a)

    @staticmethod
    def isfinite(a):
        return np.isfinite(np.asarray(a, dtype=float))

    @staticmethod
    def ascontiguousarray(a, dtype=None):
        a = np.asarray(a)
        return np.ascontiguousarray(a) if a.dtype == object else np.ascontiguousarray(a, dtype)

    def __getattr__(self, name: str):
        value = getattr(np, name)
        if isinstance(value, np.ufunc):
            raise NotImplementedError(f"numpy.{name} is not counted (bench flops)")
        return value


def _ctrqp_modules() -> list:
    return [m for name, m in sorted(sys.modules.items())
            if m is not None and (name == "ctrqp" or name.startswith("ctrqp."))]


def _dispatchers(module) -> list[tuple[str, CPUDispatcher]]:
    return [(k, v) for k, v in vars(module).items() if isinstance(v, CPUDispatcher)]


@contextlib.contextmanager
def _patched(changes: Sequence[tuple[object, str, object]]) -> Iterator[None]:
    saved = [(obj, name, getattr(obj, name)) for obj, name, _ in changes]
    try:
        for obj, name, value in changes:
            setattr(obj, name, value)
        yield
    finally:
        for obj, name, value in saved:
            setattr(obj, name, value)


def _counting_rhs(py_func: Callable) -> Callable:
    def rhs(*args):
        _TALLY["rhs"] += 1
        return py_func(*args)

    return rhs


@contextlib.contextmanager
def counting() -> Iterator[None]:
    """Within: every ctrqp kernel is its ``py_func`` and their ``numpy`` / ``math`` count (see
    the module notes); the tally starts at zero. Call kernels' ``py_func`` on
    :func:`counted_array` inputs."""
    changes: list[tuple[object, str, object]] = []
    for module in _ctrqp_modules():
        kernels = _dispatchers(module)
        for name, disp in kernels:
            fn = disp.py_func
            changes.append((module, name, _counting_rhs(fn) if name == "evaluate_rhs" else fn))
        if kernels:
            for name, shim in (("np", _Numpy()), ("math", _Math())):
                if name in vars(module):
                    changes.append((module, name, shim))
    _reset()
    with _patched(changes):
        yield


def _copied(args: tuple) -> tuple:
    return tuple(a.copy() if isinstance(a, np.ndarray) else a for a in args)


@dataclass(frozen=True)
class KernelCall:
    """One kernel call a library call made from Python: the kernel, its qualified name
    (``module.function``) and a copy of its arguments as they were passed."""

    kernel: CPUDispatcher
    name: str
    args: tuple

    def fresh_args(self) -> tuple:
        """A copy of the arguments (kernels may write into them)."""
        return _copied(self.args)


def _recorder(calls: list[KernelCall], name: str, disp: CPUDispatcher) -> Callable:
    def recorded(*args):
        calls.append(KernelCall(disp, name, _copied(args)))
        return disp(*args)

    return recorded


def record(fn: Callable[[], object]) -> list[KernelCall]:
    """The kernel calls ``fn()`` makes from Python, in order. Kernels must be compiled for
    these arguments already (run ``fn`` once before)."""
    calls: list[KernelCall] = []
    changes = [(module, name, _recorder(calls, f"{module.__name__}.{name}", disp))
               for module in _ctrqp_modules() for name, disp in _dispatchers(module)]
    with _patched(changes):
        fn()
    return calls


REPLAY_RTOL = 1e-9
"""Float tolerance of the replay check, relative to the largest float the kernel returns:
BLAS and LAPACK calls sum in another order than the replay, and iterations amplify that (a
converged residual of 1e-11 differs by about 1e-13)."""


def _leaves(out) -> list:
    if isinstance(out, tuple | list):
        return [leaf for item in out for leaf in _leaves(item)]
    return [out]


def _floats_of(x) -> bool:
    return isinstance(x, float | complex) or (isinstance(x, np.ndarray)
                                               and x.dtype.kind in "fc")


def _numbers(x) -> np.ndarray:
    a = np.asarray(x)
    return a.astype(float) if a.dtype == object else a


def _close(got, expected) -> bool:
    """The same integers and flags exactly (iteration and evaluation counts: the same
    computation), floats within :data:`REPLAY_RTOL` of the largest float returned, NaN where
    the other is NaN."""
    a, b = _leaves(got), _leaves(expected)
    if len(a) != len(b):
        return False
    floats = [_numbers(y).ravel() for y in b if _floats_of(y)]
    scale = max((float(np.abs(f[~np.isnan(f)]).max(initial=0.0)) for f in floats), default=0.0)
    for x, y in zip(a, b, strict=True):
        if not _floats_of(y):
            if not np.array_equal(np.asarray(x), np.asarray(y)):
                return False
            continue
        fx, fy = _numbers(x), _numbers(y)
        if fx.shape != fy.shape or not np.array_equal(np.isnan(fx), np.isnan(fy)):
            return False
        ok = ~np.isnan(fy)
        if not np.all(np.abs(fx[ok] - fy[ok]) <= REPLAY_RTOL * scale):
            return False
    return True


class ReplayMismatch(AssertionError):
    """The Python replay of a kernel gave other results than the compiled call."""


def count(call: KernelCall) -> dict[str, int]:
    """Flops, special-function calls and right-hand-side evaluations of ``call``, replayed in
    Python; :class:`ReplayMismatch` unless the replay returns what the compiled kernel
    returns (see :func:`_close`; bit for bit where no BLAS call is involved, as the kernels
    use no fast-math)."""
    expected = call.kernel(*call.fresh_args())
    with counting():
        got = call.kernel.py_func(*(counted_array(a) for a in call.fresh_args()))
        counts = tally()
    if not _close(got, expected):
        raise ReplayMismatch(f"the Python replay of {call.name} differs from the compiled call")
    return counts


def time_call(call: KernelCall, repeat: int = 5) -> float:
    """Best of ``repeat`` compiled calls (s), each on a fresh copy of the arguments."""
    best = math.inf
    for _ in range(repeat):
        args = call.fresh_args()
        t = time.perf_counter()
        call.kernel(*args)
        best = min(best, time.perf_counter() - t)
    return best
