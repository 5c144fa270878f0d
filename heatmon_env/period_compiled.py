"""The world's fused control period compiled to C: the one compiled form of
:func:`heatmon_env.period.build_uav_period`, used by the PettingZoo env's world
(:class:`heatmon_env.world.World`) and mapped over the copies of the batched env
(:mod:`heatmon_env.vector.compiled_period`).

:func:`period_function` is the world's period with one difference in how the safety QP is
evaluated: a robot's exact part solution is a conditional call (:class:`ConditionalFilter`,
``casadi.Function.if_else``), made only when its clipped nominal violates one of its rows,
where the expanded period evaluates every candidate of every robot always. Same
expressions, so a period's result is the expanded period's to the last bit
(``tests/test_regression_pins.py`` runs both).

:func:`compiled_period` generates its C (CasADi's code generator), and loads the library
compiled earlier from the same source (``$HEATMON_CACHE/vector``, keyed by the hash of
the source: a scenario of the same structure loads its cached library) or compiles it
with ``-O2 -fno-semantic-interposition`` (:func:`heatmon_env.compiled.compile_library`).
No file picks the compiler: :func:`heatmon_env.compiled.find_compiler` reads ``$CC`` or the
``PATH`` of the calling process.
"""

from __future__ import annotations

import logging
import os
import tempfile
import threading
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import casadi as ca

from . import compiled
from .period import build_uav_period, build_uav_step
from .safety import SafetyFilter

__all__ = ["BACKENDS", "ConditionalFilter", "PeriodCompiler", "compiled_period",
           "period_function", "period_source"]

LIBRARY = "batch_period"  # the libraries' file stem (kept: caches made before load)
FLAGS = ["-fno-semantic-interposition"]


class ConditionalFilter:
    """:meth:`heatmon_env.safety.SafetyFilter.symbolic_filter` for MX, each robot's exact
    part solution a conditional call.

    The rows, the clipped nominal ``x_box`` and each robot's largest row violation come
    from one SX function of the filter's own expressions; robot e's part
    (:func:`heatmon_env.safety.exact_qp.local_solution`, the same expressions) is
    evaluated only when its clipped nominal violates one of its rows, else its part is
    ``x_box`` (which then is the part's solution: its first candidate, the clipped
    point, holds). The combination is :meth:`SafetyFilter.symbolic_filter`'s: ``x`` is
    ``x_box`` unless some violation exceeds 1e-9.

    Parameters
    ----------
    sf : SafetyFilter
        A UAV team's filter.
    """

    def __init__(self, sf: SafetyFilter) -> None:
        self.n_var, self.robots = sf.n_var, sf.robots
        n = sf.team.n
        pv = ca.SX.sym("pv", 6 * n)
        x_nom = ca.SX.sym("x_nom", sf.n_var)
        P = [pv[3 * j:3 * j + 3] for j in range(n)]
        V = [pv[3 * n + 3 * j:3 * n + 3 * j + 3] for j in range(n)]
        _, _, h, x_box, viol, loc = sf._expressions(P, V, None, x_nom)
        self._pre = ca.Function("cbf_pre", [pv, x_nom], [h, x_box, viol])
        self._slices = [sf.table.variables(int(j)) for j in self.robots]
        self._parts = []
        for e, ((ok, x), sl) in enumerate(zip(loc, self._slices)):
            solve = ca.Function(f"cbf_part_{e}", [pv, x_nom], [ok, x])
            keep = ca.Function(f"cbf_keep_{e}", [pv, x_nom], [ca.SX(1), x_box[sl.start:sl.stop]])
            self._parts.append(ca.Function.if_else(f"cbf_cond_{e}", solve, keep))

    def symbolic_filter(self, P: list, V: list, x_nom: ca.MX) -> tuple[ca.MX, ...]:
        """``(x, found, h, solve, changed)`` as :meth:`SafetyFilter.symbolic_filter`."""
        pv = ca.vertcat(*P, *V)
        h, x_box, viol = self._pre(pv, x_nom)
        solve = ca.mmax(viol) > 1e-9
        found, x_loc, changed = 1, [], []
        for e, (part, sl) in enumerate(zip(self._parts, self._slices)):
            ok, x = part(viol[e] > 0, pv, x_nom)
            found = found * ok
            x_loc.append(x)
            changed.append(solve * (ca.mmax(ca.fabs(x - x_nom[sl.start:sl.stop])) > 1e-6))
        x_loc = ca.vertcat(*x_loc)
        return (ca.if_else(solve, x_loc, x_box), ca.if_else(solve, found, 1.0), h, solve,
                ca.vertcat(*changed))


def period_function(world: Any) -> ca.Function:
    """The world's fused period (same input ``z`` and output as ``World._period``) with
    each robot's exact QP part a conditional call (:class:`ConditionalFilter`; teams of
    UAVs). ``world`` is a :class:`heatmon_env.world.World`.

    Returns
    -------
    casadi.Function
        ``z -> [xi_end, cost, p_end, v_end, (d_min, violations) per kind, found, solves,
        interventions, h_min]`` of :func:`heatmon_env.period.build_uav_period`.
    """
    if world.team.ugv.size:
        raise ValueError("period_function: teams of UAVs only (UGVs run the scalar path)")
    step = (build_uav_step(world.team, world.dt, ConditionalFilter(world.safety), sym=ca.MX)
            if world.use_safety else None)
    return build_uav_period(world.team, world.m, world.n_sub, world.dt, world.horizon,
                            world.safety if world.use_safety else None, world._heat.f,
                            world.monitor, step=step)


def period_source(world: Any) -> tuple[str, str]:
    """The C source of :func:`period_function` and the function's name."""
    fn = period_function(world)
    with tempfile.TemporaryDirectory(prefix="heatmon_gen_") as tmp:
        gen = ca.CodeGenerator(f"{LIBRARY}.c", {"with_header": False})
        gen.add(fn)
        return Path(gen.generate(str(tmp) + os.sep)).read_text(), fn.name()


def compiled_period(world: Any, opt: str = "-O2", *, compile: bool = True,
                    find_compiler: Callable[[], str | None] | None = None,
                    compile_library: Callable[..., Path] | None = None,
                    source: tuple[str, str] | None = None,
                    ) -> tuple[ca.Function | None, str | None]:
    """:func:`period_function` compiled to C and loaded, or the reason it could not be.

    Parameters
    ----------
    world : World
        A world of a team of UAVs.
    opt : str
        The compiler's optimisation flag (never ``-ffast-math``: results must stay the
        interpreted function's).
    compile : bool
        False: only load a library compiled earlier from the same source (the reason is
        ``"not cached"`` when there is none).
    find_compiler, compile_library : callable, optional
        Those of :mod:`heatmon_env.compiled` by default.
    source : (str, str), optional
        :func:`period_source` of ``world``, when already generated.

    Returns
    -------
    function : casadi.Function or None
        The compiled period (``casadi.external``), None when there is no compiler, it
        failed, or (``compile=False``) it is not cached.
    reason : str or None
        Why not, when ``function`` is None.
    """
    find_compiler = find_compiler or compiled.find_compiler
    compile_library = compile_library or compiled.compile_library
    cache = compiled.cache_root() / "vector"
    try:
        src, name = source if source is not None else period_source(world)
        if not compile:
            lib = compiled.cached_library(LIBRARY, {f"{LIBRARY}.c": src}, FLAGS, cache, opt)
            return (ca.external(name, str(lib)), None) if lib is not None else (None, "not cached")
        cc = find_compiler()
        if cc is None:
            return None, "no C compiler ($CC, gcc or cc on PATH)"
        # calls of the generated helpers (casadi_sq, casadi_fmin, ...) bound inside the
        # library, so they inline: the same arithmetic, ~13 % less time
        lib = compile_library(LIBRARY, {f"{LIBRARY}.c": src}, FLAGS, cache, cc, opt)
        return ca.external(name, str(lib)), None
    except Exception as err:  # noqa: BLE001  (compile error, timeout: the interpreted period)
        return None, f"compiling the period failed ({err})"


BACKENDS = ("auto", "compiled", "vm")
#: control periods a world runs interpreted before it looks for (and, with ``"auto"``,
#: starts compiling) its compiled period: short runs never pay for generating the C
JIT_AFTER = 100
_log = logging.getLogger(__name__)


class PeriodCompiler:
    """Which function evaluates a world's fused period: the compiled one once it is there.

    ``"vm"``: CasADi's virtual machine always. ``"compiled"``: the compiled period from the
    first period on (compiled then, when not cached; a ``RuntimeError`` without a compiler).
    ``"auto"`` (the default of :class:`heatmon_env.world.World`): interpreted for the first
    ``jit_after`` periods; then the cached library is loaded, or the C is generated and
    compiled in a background thread while the interpreted period keeps running, and the
    compiled one takes over when it is ready. Without a compiler, or when compiling fails,
    the world stays interpreted and a ``RuntimeWarning`` says why. Both functions give the
    same result to the last bit, so when the switch happens changes nothing.

    Parameters
    ----------
    world : World
        A team of UAVs (the fused period).
    backend : {"auto", "compiled", "vm"}
    jit_after : int
        Periods before ``"auto"`` looks for the compiled period.
    """

    def __init__(self, world: Any, backend: str = "auto", jit_after: int = JIT_AFTER) -> None:
        if backend not in BACKENDS:
            raise ValueError(f"backend: must be one of {BACKENDS}, got {backend!r}")
        if jit_after < 0:
            raise ValueError(f"jit_after: must be >= 0, got {jit_after}")
        self.world, self.backend, self.jit_after = world, backend, int(jit_after)
        self.fallback: str | None = None  #: why ``"auto"`` stays interpreted
        self._thread: threading.Thread | None = None
        self._result: tuple[ca.Function | None, str | None] | None = None
        self._done = backend == "vm"  # nothing more to look for

    def first(self) -> ca.Function | None:
        """The compiled period for the first period (``"compiled"`` only), else None."""
        if self.backend != "compiled":
            return None
        self._done = True
        fn, why = compiled_period(self.world)
        if fn is None:
            raise RuntimeError(f"backend 'compiled': {why}")
        return fn

    def poll(self, periods: int) -> ca.Function | None:
        """The compiled period when it has just become available, else None.

        Parameters
        ----------
        periods : int
            Periods the world has run.
        """
        if self._done or periods < self.jit_after:
            return None
        if self._thread is None:
            src = period_source(self.world)  # in this thread: it reads the world's filter
            fn, _ = compiled_period(self.world, compile=False, source=src)
            if fn is not None:
                self._done = True
                return fn
            if compiled.find_compiler() is None:
                self._give_up("no C compiler ($CC, gcc or cc on PATH)")
                return None
            self._thread = threading.Thread(target=self._compile, args=(src,), daemon=True,
                                            name="heatmon-period-compile")
            self._thread.start()
            return None
        if self._thread.is_alive():
            return None
        self._done = True
        fn, why = self._result or (None, "the compiler thread ended without a result")
        if fn is None:
            self._give_up(why)
        return fn

    def _compile(self, src: tuple[str, str]) -> None:
        self._result = compiled_period(self.world, source=src)

    def _give_up(self, why: str | None) -> None:
        _log.debug("period compile: %s", why)
        self._done = True
        self.fallback = why
        warnings.warn(f"the world's period runs interpreted by CasADi (slower): {why}",
                      RuntimeWarning, stacklevel=3)

    def __getstate__(self) -> dict:  # a copy looks again (a running thread stays here)
        return {"world": self.world, "backend": self.backend, "jit_after": self.jit_after}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["world"], state["backend"], state["jit_after"])
