"""The NMPC policy's solver calls: buffered evaluations, the real-time iteration, the fallback.

:class:`SolverCalls` is the part of :class:`agents.nmpc.policy.NMPCPolicy` that evaluates
the problem's compiled functions on bound arrays (:class:`~agents.nmpc.calls.BufferedCall`):
the real-time iteration (with the full ``sqp`` solve as its fallback), the full solvers and
the cost terms.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from .calls import BufferedCall
from .rti import QP_OK
from .solvers import Problem, quiet_stdout

__all__ = ["SolverCalls"]

F = NDArray[np.float64]


class SolverCalls:
    """Solver calls of one agent's NMPC (mixed into :class:`~agents.nmpc.policy.NMPCPolicy`,
    which holds the buffers ``_calls``, ``_lam_x``, ``_lam_g``, ``_rti_iterations``,
    ``_rti_call``, the counter ``rti_fallbacks`` and ``_problem()``)."""

    _calls: dict[tuple[int, str], BufferedCall | None]
    _lam_x: F
    _lam_g: F
    _rti_iterations: F
    _rti_fn: bool
    _rti_call: BufferedCall | None
    rti_fallbacks: int

    def _call(self, problem: Problem, name: str) -> BufferedCall | None:
        """The buffered evaluation of one of ``problem``'s functions (made on first use)."""
        key = (id(problem), name)
        call = self._calls.get(key)
        if call is None and key not in self._calls:
            if name == "rti":
                fn = problem.functions["rti"] if problem.functions else None
            elif name == "solver":  # the full solver is made on its first read
                fn = problem.solver
            elif name == "score":  # compiled only (agents.nmpc.score)
                fn = problem.functions.functions.get("score") if problem.functions else None
            else:
                fn = {"terms": problem.terms, "scorer": problem.scorer}[name]
            if not isinstance(fn, ca.Function):
                self._calls[key] = None  # the interpreted real-time iteration: a callable
                return None
            with quiet_stdout():  # a solver's memory (qpOASES prints its banner) is made here
                call = self._calls[key] = BufferedCall(fn)
            if name == "solver":
                form = problem.formulation
                for arg, val in (("lbx", form.lbx), ("ubx", form.ubx), ("lbg", form.lbg),
                                 ("ubg", form.ubg)):
                    call.arg(arg)[:] = val
        return call

    def call_solver(self, x0: F, p: F) -> tuple[dict, dict]:
        """One solve from ``x0``, warm-started multipliers; the result and solver stats.

        ``solver="rti"``: the real-time iteration, and the full ``sqp`` solve from the
        same start when its QP fails or its result is not finite (counted in
        ``stats().extra["rti_fallbacks"]``).
        """
        pr = self._problem()
        if self._rti_fn:
            res, stats = self._rti(pr, x0, p)
            if stats["success"]:
                return res, stats
            return self._rti_fallback(pr, x0, p)
        return self._full_solve(pr, x0, p)

    def _full_solve(self, pr: Problem, x0: F, p: F) -> tuple[dict, dict]:
        call = self._call(pr, "solver")
        call.arg("x0")[:] = x0
        call.arg("p")[:] = p
        call.arg("lam_x0")[:] = self._lam_x
        call.arg("lam_g0")[:] = self._lam_g
        call()
        return {"x": call.out("x"), "lam_x": call.out("lam_x"),
                "lam_g": call.out("lam_g")}, call.stats()

    def _rti(self, pr: Problem, x0: F, p: F) -> tuple[dict, dict]:
        call = self._call(pr, "rti")
        if call is None:  # interpreted
            x, lam_x, lam_g, info = pr.functions["rti"](x0, p, self._lam_g,
                                                       int(self._rti_iterations[0]))
        else:
            args = call.args
            args[0][:] = x0
            args[1][:] = p
            args[2][:] = self._lam_g
            args[3][:] = self._rti_iterations
            call()
            x, lam_x, lam_g, info = call.res
        ok = int(info[0]) in QP_OK and bool(np.isfinite(x).all())
        status = "rti" if ok else f"rti_qp_failed: {int(info[0])}"
        return ({"x": x, "lam_x": lam_x, "lam_g": lam_g},
                {"success": ok, "return_status": status, "iter_count": int(info[1])})

    def _rti_compiled(self, x0: F, p: F) -> tuple[F, F, F, bool, str, int]:
        """The compiled real-time iteration on its bound arrays: ``x, lam_x, lam_g`` (the
        call's own outputs, overwritten by the next call), success, status, iterations."""
        args = self._rti_call.args
        args[0][:] = x0
        args[1][:] = p
        args[2][:] = self._lam_g
        args[3][:] = self._rti_iterations
        self._rti_call()
        x, lam_x, lam_g, info = self._rti_call.res
        flag = int(info[0])
        if flag in QP_OK and np.isfinite(x).all():
            return x, lam_x, lam_g, True, "rti", int(info[1])
        return x, lam_x, lam_g, False, f"rti_qp_failed: {flag}", int(info[1])

    def _rti_fallback(self, pr: Problem, x0: F, p: F) -> tuple[dict, dict]:
        """The full ``sqp`` solve after a failed real-time iteration (as ``call_solver``)."""
        self.rti_fallbacks += 1
        res, stats = self._full_solve(pr, x0, p)
        stats["return_status"] = f"rti_fallback: {stats.get('return_status')}"
        return res, stats

    def _cost_terms(self, pr: Problem, x: F, p: F) -> list[float]:
        if pr.functions is None:
            return np.asarray(pr.terms(x, p), float).ravel().tolist()
        call = self._call(pr, "terms")
        call.args[0][:] = x
        call.args[1][:] = p
        call()
        return call.res[0].tolist()
