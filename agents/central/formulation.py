"""The team's NLP: one problem over every agent's curve, the sum of the agents' costs (7).

The centralised reference of the decentralised NMPC (:mod:`agents.nmpc`): the decision
variables are the free control points of every agent's curve (and one slack softening
every inequality), the heats are predicted from the joint curves (all agents on the same
time base, the nearest-robot rule of Sec. III-D over the whole team), and the cost is the
sum over the agents of the decentralised cost ``sum_k ||xi_k||_H^2 + J_v + J_u + J_r +
J_z``: each agent's heat term is then the same prediction, so the heat weighs ``N`` times.
The constraints are each agent's: the limits (10)-(11), the area (8)-(9) and the
continuity (18)-(20), built by the very functions of :mod:`agents.nmpc.formulation`.
The buffered half-spaces (21) separate an agent from the others' *shared* curves; with
the curves decided together they have no counterpart here, and a team that sets them is
refused.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from heatmon_env import bezier

from ..nmpc.formulation import (
    SLACK_L1,
    SLACK_L2,
    _area,
    _continuity_weights,
    _heat_cost,
    _heat_prediction,
    _height_cost,
    _reference,
    _reference_cost,
    _SoftConstraints,
    _uav_input_cost,
    _uav_motion_limits,
    _ugv_heading,
    _ugv_input_cost,
    _ugv_inputs,
    _ugv_motion_limits,
    _velocity_cost,
)
from ..nmpc.structure import ProblemStructure

__all__ = ["AGENT_PARAMETERS", "TEAM_TERMS", "TeamFormulation", "formulate_team",
           "team_layout"]

F = NDArray[np.float64]

#: Cost terms of the team's problem, summed over the agents (the heat once per agent).
TEAM_TERMS = ("heat", "J_v", "J_u", "J_r", "J_z", "slack")
#: Per-agent parameters, in layout order.
AGENT_PARAMETERS = ("p0", "v0", "a0", "theta0", "prev")


@dataclass
class TeamFormulation:
    """``min f(x, p) s.t. lbg <= g(x, p) <= ubg, lbx <= x <= ubx`` for the whole team.

    ``x`` holds agent 0's free coordinates, then agent 1's, ..., and last the slack;
    ``x_slices[j]`` are agent ``j``'s. ``slices`` name the parameters: ``"{j}.p0"`` etc.
    per agent (:data:`AGENT_PARAMETERS`), and the shared ``xi0, poi, gains, h``.
    ``agent_terms`` are the cost terms of each agent alone (its share of the sum), for
    the check that the sum is the team's cost.
    """

    structures: tuple[ProblemStructure, ...]
    x: ca.SX
    p: ca.SX
    f: ca.SX
    g: ca.SX
    terms: ca.SX
    agent_terms: ca.SX
    lbx: F
    ubx: F
    lbg: F
    ubg: F
    slices: dict[str, slice]
    x_slices: tuple[slice, ...]
    n_p: int
    previous_basis: F


def check_team(sts: list[ProblemStructure]) -> None:
    """Refuse a team the joint problem cannot hold, in one line naming the setting.

    Raises
    ------
    ValueError
        No agent; agents with different prediction steps or horizons (the joint heat
        prediction runs on one grid); the buffered half-spaces (21) set.
    """
    if not sts:
        raise ValueError("central: agents: must be at least one, got none")
    n_f, dt = sts[0].n_f, sts[0].dt
    for j, st in enumerate(sts):
        if st.n_f != n_f or abs(st.dt - dt) > 1e-12:
            raise ValueError(f"central: nmpc.dt: every agent must predict on one grid (agent 0:"
                             f" dt {dt} s, N_f {n_f}), agent {j} has dt {st.dt} s, N_f {st.n_f}")
        if st.buffered_halfspace:
            raise ValueError(f"central: nmpc.buffered_halfspace: must be false (the team's"
                             f" curves are decided together), agent {j} sets it")


def team_layout(sts: list[ProblemStructure]) -> tuple[dict[str, slice], int]:
    """Slices of the team's parameter vector by name, and its length."""
    m = sts[0].m
    sizes: list[tuple[str, int]] = []
    for j, st in enumerate(sts):
        sizes += [(f"{j}.p0", st.d), (f"{j}.v0", st.d), (f"{j}.a0", st.d), (f"{j}.theta0", 1),
                  (f"{j}.prev", st.d * st.n_f)]
    sizes += [("xi0", m), ("poi", 2 * m), ("gains", 6 * m), ("h", m)]
    out, o = {}, 0
    for name, n in sizes:
        out[name] = slice(o, o + n)
        o += n
    return out, o


def _agent(st: ProblemStructure, c: _SoftConstraints, x: ca.SX, par, j: int
           ) -> tuple[ca.SX, list[ca.SX]]:
    """Agent ``j``'s stage positions, constraints (into ``c``) and cost terms J_v..J_z."""
    d, n_f = st.d, st.n_f
    state = (par(f"{j}.p0"), par(f"{j}.v0"), par(f"{j}.a0"))
    fixed = [sum(float(w) * s for w, s in zip(row, state) if w != 0.0)
             for row in _continuity_weights(st)]
    free = [x[i * d:(i + 1) * d] for i in range(len(st.free_rows))]
    cp = ca.horzcat(*fixed, *free).T  # (4, d)
    pos, vel, acc = _reference(st, cp)
    steps = list(range(2, 2 * n_f + 1, 2))
    pos_k, vel_k = pos[steps, :], vel[steps, :]
    if st.uav:
        _uav_motion_limits(c, st, vel_k, acc)
        _area(c, st, pos_k)
        j_u, _ = _uav_input_cost(st, acc[steps[:-1], :])
        j_z, _ = _height_cost(st, pos_k[:, 2])
    else:
        v_lin, omega = _ugv_inputs(st, vel_k, _ugv_heading(st, vel, par(f"{j}.theta0")))
        _ugv_motion_limits(c, st, v_lin, omega)
        _area(c, st, pos_k)
        j_u, _ = _ugv_input_cost(st, v_lin, omega)
        j_z = ca.SX(0)
    j_v, _ = _velocity_cost(st, vel_k)
    j_r, _ = _reference_cost(st, pos_k, ca.reshape(par(f"{j}.prev"), d, n_f).T)
    return pos[:, 0:2], [j_v, j_u, j_r, j_z]


def formulate_team(sts: list[ProblemStructure]) -> TeamFormulation:
    """The team's NLP (see the module doc); ``sts[j]`` is agent ``j``'s own structure."""
    check_team(sts)
    sts = list(sts)
    n = len(sts)
    slices, n_p = team_layout(sts)
    p = ca.SX.sym("p", n_p)

    def par(name: str) -> ca.SX:
        return p[slices[name]]

    sizes = [st.n_free for st in sts]
    offs = np.r_[0, np.cumsum(sizes)].astype(int)
    x = ca.SX.sym("x", int(offs[-1]) + 1)
    slack = x[int(offs[-1])]
    x_slices = tuple(slice(int(offs[j]), int(offs[j + 1])) for j in range(n))
    c = _SoftConstraints(slack)
    stage_xy, costs = [], []
    for j, st in enumerate(sts):
        xy, terms = _agent(st, c, x[x_slices[j]], par, j)
        stage_xy.append(xy)
        costs.append(terms)
    # the joint heat prediction: agent 0's own position first, the others as its "others"
    # (column q N_others + r of (2, (2 N_f + 1) N_others), as the decentralised problem)
    n_stage = 2 * sts[0].n_f + 1
    others = None
    if n > 1:
        others = ca.horzcat(*[ca.horzcat(*[stage_xy[r][q, :].T for r in range(1, n)])
                              for q in range(n_stage)])
    st0 = dataclasses.replace(sts[0], n_others=n - 1)
    heat, _ = _heat_cost(_heat_prediction(st0, par, stage_xy[0], others), par("h"))
    j_s = SLACK_L1 * slack + SLACK_L2 * slack**2
    per = [ca.vertcat(heat, *cj) for cj in costs]  # agent j's cost (7) without the slack
    agent_terms = ca.horzcat(*per)  # (5, N)
    terms = ca.vertcat(ca.sum2(agent_terms), j_s)  # TEAM_TERMS
    lbx = np.r_[np.concatenate([np.zeros(st.n_free) for st in sts]), 0.0]
    ubx = np.r_[np.concatenate([np.tile(np.array(st.area[:st.d]), len(st.free_rows))
                                for st in sts]), np.inf]
    tau = np.arange(2 * sts[0].n_f + 1) * sts[0].dt / 2.0
    steps = list(range(2, 2 * sts[0].n_f + 1, 2))
    return TeamFormulation(
        structures=tuple(sts), x=x, p=p, f=ca.sum1(terms), g=ca.vertcat(*c.rows), terms=terms,
        agent_terms=agent_terms, lbx=lbx, ubx=ubx, lbg=np.asarray(c.lbg),
        ubg=np.asarray(c.ubg), slices=slices, x_slices=x_slices, n_p=n_p,
        previous_basis=bezier.bernstein((tau[steps] + sts[0].control_dt) / sts[0].horizon))
