"""The fused control period of :mod:`heatmon_env.world`, compiled to C, over all copies.

:func:`period_function` is the world's period (:func:`heatmon_env.period.build_uav_period`
over :func:`~heatmon_env.period.build_uav_step`: references (1), trackers (27), the CBF-QP
(22)-(25), input bound (25), double integrator (26), the true distances of
:class:`~heatmon_env.safety.monitor.Monitor`, the heats' RK4), with one difference in how
the safety QP is evaluated: a robot's exact part solution is a conditional call
(:class:`ConditionalFilter`, ``casadi.Function.if_else``), made only when its clipped
nominal violates one of its rows, where the world's expanded period evaluates every
candidate of every robot always. Same expressions, so a period's result is the world's.

:func:`compiled_period` generates its C (CasADi's code generator), compiles it with
``-O2 -fno-semantic-interposition`` into ``$HEATMON_CACHE/vector``
(:func:`heatmon_env.compiled.compile_library`, keyed by the hash of the source: a
scenario of the same structure loads its cached library) and loads it;
:class:`MappedPeriod` maps it over the B copies (one call per period, copy ``e`` in
column ``e``). Without a C compiler, or if compiling fails,
:func:`compiled_period` returns the reason and the batch runs its numpy path
(:class:`heatmon_env.vector.BatchWorld` logs it once and records it).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import casadi as ca

from ..compiled import cache_root, compile_library, find_compiler
from ..robots import BufferedFunction
from ..safety import SafetyFilter
from ..world import World, build_uav_period, build_uav_step

__all__ = ["ConditionalFilter", "MappedPeriod", "compiled_period", "period_function"]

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


def period_function(world: World) -> ca.Function:
    """The world's fused period (same input ``z`` and output as ``World._period``) with
    each robot's exact QP part a conditional call (:class:`ConditionalFilter`; teams of
    UAVs).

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


def compiled_period(world: World, opt: str = "-O2") -> tuple[ca.Function | None, str | None]:
    """:func:`period_function` compiled to C and loaded, or the reason it could not be.

    Parameters
    ----------
    world : World
        A world of a team of UAVs.
    opt : str
        The compiler's optimisation flag (never ``-ffast-math``: results must stay the
        interpreted function's).

    Returns
    -------
    function : casadi.Function or None
        The compiled period (``casadi.external``), None when there is no compiler or it
        failed.
    reason : str or None
        Why not, when ``function`` is None.
    """
    cc = find_compiler()
    if cc is None:
        return None, "no C compiler ($CC, gcc or cc on PATH)"
    try:
        fn = period_function(world)
        with tempfile.TemporaryDirectory(prefix="heatmon_gen_") as tmp:
            gen = ca.CodeGenerator("batch_period.c", {"with_header": False})
            gen.add(fn)
            src = Path(gen.generate(str(tmp) + os.sep)).read_text()
        # calls of the generated helpers (casadi_sq, casadi_fmin, ...) bound inside the
        # library, so they inline: the same arithmetic, ~13 % less time
        lib = compile_library("batch_period", {"batch_period.c": src},
                              ["-fno-semantic-interposition"], cache_root() / "vector", cc, opt)
        return ca.external(fn.name(), str(lib)), None
    except Exception as err:  # noqa: BLE001  (compile error, timeout: the numpy path)
        return None, f"compiling the period failed ({err})"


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
