"""The world's fused control period compiled to C, over all copies.

Two compiled forms, the same period: :class:`heatmon_env.vector.period_kernel.PeriodKernel`
(the default, one thread), generated from the same SX functions with the copies innermost
(vectors of copies), and :class:`MappedPeriod`, the per-copy compiled period of
:mod:`heatmon_env.period_compiled` (the one the PettingZoo env's world runs too) mapped
over the B copies (one call per period, copy ``e`` in column ``e``; with threads). Without
a C compiler, or if compiling fails, :func:`compiled_batch` returns the reason and the
batch runs its numpy path (:class:`heatmon_env.vector.BatchWorld` logs it once and
records it).
"""

from __future__ import annotations

import logging
import platform

import casadi as ca

from .. import period_compiled
from ..compiled import compile_library, find_compiler
from ..period_compiled import ConditionalFilter, period_function
from ..robots import BufferedFunction
from ..world import World
from .period_kernel import PeriodKernel

__all__ = ["ConditionalFilter", "MappedPeriod", "compiled_batch", "compiled_period",
           "period_function"]

log = logging.getLogger(__name__)

#: ``platform.machine()`` names of the CPUs the period kernel is generated for
X86_64 = ("x86_64", "AMD64")


def compiled_period(world: World, opt: str = "-O2") -> tuple[ca.Function | None, str | None]:
    """:func:`heatmon_env.period_compiled.compiled_period` (compiling when not cached)."""
    return period_compiled.compiled_period(world, opt, find_compiler=find_compiler,
                                           compile_library=compile_library)


def compiled_batch(world: World, n_copies: int, threads: int = 1, kernel: bool = True,
                   vector_math: bool = True,
                   ) -> tuple[PeriodKernel | MappedPeriod | None, str | None]:
    """The compiled period of a batch: the kernel (``kernel``, one thread, x86-64; when it
    cannot be built, logged) or the mapped per-copy period; ``(None, reason)`` when
    neither compiles. ``vector_math`` False: the kernel with the scalar math functions,
    the per-copy period to the last bit on every CPU."""
    cc = find_compiler()
    # the kernel's vectors are x86-64's (SSE2 / AVX2 / AVX-512 chosen at run time)
    if kernel and threads == 1 and cc is not None and platform.machine() in X86_64:
        try:
            return PeriodKernel(world, n_copies, cc, None if vector_math else False), None
        except (RuntimeError, NotImplementedError) as err:
            log.info("batched env: the per-copy compiled period (the kernel: %s)", err)
    fn, why = compiled_period(world)
    return (MappedPeriod(fn, n_copies, threads) if fn is not None else None), why


class MappedPeriod:
    """A period function evaluated for B copies in one call.

    Parameters
    ----------
    fn : casadi.Function
        ``z (nz) -> out (n_out)``, one copy.
    n_copies : int
        B.
    threads : int
        1: the copies one after the other; more: CasADi's thread map over them.

    Attributes
    ----------
    z : ndarray, shape (B, nz)
        The inputs, row ``e`` copy ``e``'s (a view of the call's buffer).
    out : ndarray, shape (B, n_out)
        The outputs of the last call (a view).
    """

    def __init__(self, fn: ca.Function, n_copies: int, threads: int = 1) -> None:
        if threads < 1:
            raise ValueError(f"threads: must be >= 1, got {threads}")
        self._setup(fn, n_copies, threads)

    def _setup(self, fn: ca.Function, n_copies: int, threads: int) -> None:
        self._spec = (fn, n_copies, threads)
        mapped = fn.map(n_copies, "thread", threads) if threads > 1 else fn.map(n_copies)
        self._f = BufferedFunction(mapped)
        # column-major (nz, B) is row-major (B, nz): copy e's input is row e
        self.z = self._f.args[0].reshape(n_copies, fn.nnz_in(0))
        self.out = self._f.res[0].reshape(n_copies, fn.nnz_out(0))

    def __call__(self) -> None:
        self._f()

    def __getstate__(self) -> dict:
        return {"spec": self._spec, "z": self.z.copy(), "out": self.out.copy()}

    def __setstate__(self, state: dict) -> None:  # the views bound to the new buffers
        self._setup(*state["spec"])
        self.z[:] = state["z"]
        self.out[:] = state["out"]
