"""The NMPC's act through the compiled ``nmpc_act`` (:mod:`agents.nmpc.act_c`).

:class:`FusedAct` is the part of :class:`agents.nmpc.policy.NMPCPolicy` that binds the
inputs of ``nmpc_act`` once per episode and, each period, writes what the info holds into
them, calls it and reads its outputs: the parameters, the start, the solve and the curve
in one C call, equal bit for bit to the policy's numpy path (``parameters``,
``initial_guess``, the real-time iteration, the curve's assembly), which still serves a
failed solve's fallback, the interpreted functions and the other solvers.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from heatmon_env.info_arrays import others_array

from .calls import BufferedCall
from .solvers import Problem
from .warm_start import MULTISTART_PERIOD, N_CANDIDATES, WarmStart

__all__ = ["FusedAct"]

F = NDArray[np.float64]


class FusedAct:
    """The compiled act's binding (mixed into :class:`~agents.nmpc.policy.NMPCPolicy`,
    which holds ``_p``, ``_h``, ``_poi_w``, ``_acc_row``, ``_lam_g``, ``_events``,
    ``_warm_start``, ``_success``, ``_d`` and ``_call``)."""

    _act_call: BufferedCall | None
    _warm_start: WarmStart
    _p: F
    _h: F
    _poi_w: F
    _acc_row: F
    _lam_g: F
    _events: bool
    _d: int
    _success: list[bool]

    def _bind_act(self, problem: Problem, poi_xy: F, iterations: int) -> None:
        """Bind ``nmpc_act``'s constant inputs for a new episode (None without it)."""
        fn = problem.functions.functions.get("act") if problem.functions else None
        self._act_call = call = BufferedCall(fn) if fn is not None else None
        if call is None:
            return
        a = call.args
        sl = problem.formulation.slices
        a[0][:] = self._p  # the parameters' constant part: gains, H
        a[0][sl["h"]] = self._h
        a[5][:] = 1.0  # every POI present (POI events overwrite it each period)
        a[6][:] = np.ravel(poi_xy)
        a[8][:] = 0.0
        a[9][:] = -1.0
        a[9][0] = float(iterations)
        a[9][N_CANDIDATES] = 0.0  # no timing of the sub-calls (bench/nmpc_act.py sets it)
        self._lam_g = a[8]  # the solve's multipliers are the next call's input
        d = self._d
        self._act_a0 = a[1][6:6 + d]
        self._act_cps = a[2].reshape(4, 3)
        st = problem.structure
        self._act_others = a[7].reshape(st.n_others, 4, 3) if st.n_others else None

    def _act_compiled(self, info: Any, prev: F) -> tuple[F, F, F, bool, str, int, F, F]:
        """One call of ``nmpc_act``: ``x, lam_x, lam_g`` (its own outputs, overwritten by
        the next call), success, status, iterations, the start and the parameters."""
        call = self._act_call
        a = call.args
        state = a[1]
        state[0:3] = info["position"]
        state[3:6] = info["velocity"]
        np.dot(self._acc_row, prev, out=self._act_a0)  # (20), numpy's own product
        state[6 + self._d] = info.get("theta", 0.0)
        self._act_cps[...] = info["control_points"]
        xi = info["xi"]
        a[3][:] = xi
        a[4][:] = self._poi_w
        active = None
        if self._events:
            a[6][:] = np.ravel(info["poi_xy"])
            active = info.get("poi_active")
            a[5][:] = 1.0 if active is None else active
        if self._act_others is not None:
            self._act_others[...] = others_array(info, "control_points")
        ws = self._warm_start
        ws.calls += 1
        scored = not ((ws.calls - 1) % MULTISTART_PERIOD and (not self._success
                                                               or self._success[-1]))
        ctrl = a[9]
        ctrl[1] = scored
        if scored:  # the candidates' POIs, ranked as warm_start.candidates ranks them
            h = self._h * self._poi_w
            if active is not None:
                h = h * active
            order = np.argsort(-(h * np.asarray(xi, float) ** 2))[: N_CANDIDATES - 2]
            ctrl[2:N_CANDIDATES] = -1.0
            ctrl[2:2 + order.size] = order
        call()
        x, lam_x, lam_g, out_info, p, x0, _out, score, ok, _cpu = call.res
        ws.scores = score.copy() if scored else None
        flag = int(out_info[0])
        good = bool(ok[0])
        return (x, lam_x, lam_g, good, "rti" if good else f"rti_qp_failed: {flag}",
                int(out_info[1]), x0, p)
