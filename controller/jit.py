"""The compiler of the hot float kernels: numba, ahead of the first tick.

Each kernel is written once as plain Python on floats and tuples (the reference, which the
tests run under CPython) and compiled from that same source with :func:`compiled`; the
walking tick calls the compiled one. No fastmath: the compiled code does the reference's
IEEE operations in the reference's order, so the two agree to rounding (tests compare them
on random inputs).

Why numba (measured on the leg IK, `leg_ik_floats`: CPython 3.8-5.1 µs a call, numba
0.58-0.61 µs, Cython 0.55-0.79 µs): the same speed as Cython, and numba installs from wheels
with no C compiler, no build step and nothing to rebuild after an edit. Its costs: ~0.6 s to
import, and a compile on the first call of each kernel in a fresh checkout (~1-3 s), which
``cache=True`` writes next to the source (``__pycache__``) for every later process. A
process that ticks in real time or forks (the lab loop, sweep workers, forked trials) calls
:func:`warm_up` first, so no compile ever lands inside a tick or in a forked child.
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Callable
from typing import Any, TypeVar

import numba
import numba.extending

F = TypeVar("F", bound=Callable[..., Any])

_LOG = logging.getLogger(__name__)
_WARM_UPS: list[Callable[[], None]] = []
_warm = False


def compiled(fn: F) -> F:
    """``fn`` compiled in nopython mode (cached on disk), same signature; ``fn`` itself stays
    the Python reference."""
    return numba.njit(cache=True, nogil=True)(fn)  # type: ignore[return-value]


def entry_point(kernel: F, *example_args: Any) -> F:
    """The machine code of ``kernel`` (a :func:`compiled` one) for the types of
    ``example_args``, compiled (or loaded from the cache) now if need be.

    Calling it skips numba's dispatch, which types every argument on every call: ~1 µs a
    call with nested tuples of floats (`leg_joint_refs`: 2.3 µs -> 1.3 µs), ~0.2-0.4 µs
    with a few floats. Its arguments are converted to those types as numba converts them
    (numbers are coerced; a tuple of another length, an array of another dtype raise
    TypeError), so it is for call sites whose argument types never change. It does not check
    an array's layout: a strided view (a column, a transposed array) is read as if it were
    contiguous, silently wrong — pass only arrays the call site owns and made contiguous.
    """
    from numba.core.typing.typeof import Purpose, typeof

    sig = tuple(typeof(a, Purpose.argument) for a in example_args)
    kernel.compile(sig)  # type: ignore[attr-defined]
    return kernel.overloads[sig].entry_point  # type: ignore[attr-defined, no-any-return]


def monotonic_ns() -> int:
    """The monotonic clock [ns] (`time.perf_counter_ns`'s, CLOCK_MONOTONIC), callable from
    compiled code too (there: one clock_gettime call, no Python; on a platform other than
    64-bit Linux compiled code reads 0, no time): for a kernel that times its own work."""
    return time.perf_counter_ns()


# clock_gettime's clock and struct timespec (tv_sec, tv_nsec: two 64-bit integers) as 64-bit
# Linux lays them out; elsewhere the compiled clock is not built.
_CLOCK_GETTIME = sys.platform == "linux" and sys.maxsize > 2**32
_CLOCK_MONOTONIC = getattr(time, "CLOCK_MONOTONIC", 1)


@numba.extending.intrinsic  # type: ignore[misc]
def _clock_gettime_monotonic_ns(typingctx: Any) -> Any:
    from llvmlite import ir
    from numba.core import cgutils

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        i64, i32 = ir.IntType(64), ir.IntType(32)
        timespec = ir.LiteralStructType([i64, i64])
        fn = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(i32, [i32, timespec.as_pointer()]), "clock_gettime"
        )
        ts = cgutils.alloca_once(builder, timespec)
        rc = builder.call(fn, [ir.Constant(i32, _CLOCK_MONOTONIC), ts])
        sec = builder.load(cgutils.gep_inbounds(builder, ts, 0, 0))
        nsec = builder.load(cgutils.gep_inbounds(builder, ts, 0, 1))
        ns = builder.add(builder.mul(sec, ir.Constant(i64, 1_000_000_000)), nsec)
        # (clock_gettime fails only for a bad clock id: 0, never uninitialised memory)
        return builder.select(
            builder.icmp_signed("==", rc, ir.Constant(i32, 0)), ns, ir.Constant(i64, 0)
        )

    return numba.types.int64(), codegen


@numba.extending.overload(monotonic_ns)  # type: ignore[misc]
def _monotonic_ns_compiled() -> Any:
    if _CLOCK_GETTIME:
        return lambda: _clock_gettime_monotonic_ns()  # type: ignore[call-arg]
    return lambda: 0


def on_warm_up(fn: Callable[[], None]) -> Callable[[], None]:
    """Register a function that calls some kernels once with the types the tick uses."""
    _WARM_UPS.append(fn)
    return fn


def warm_up() -> None:
    """Compile (or load from the cache) every kernel, once per process; says so in the log,
    as the first time in a checkout takes ~20 s with nothing else to show."""
    global _warm
    if _warm:
        return
    _LOG.info("loading the controller's kernels (the first time in a checkout: compiling, ~20 s)")
    t0 = time.perf_counter()
    for fn in _WARM_UPS:
        fn()
    _warm = True
    _LOG.info("kernels ready in %.1f s", time.perf_counter() - t0)
