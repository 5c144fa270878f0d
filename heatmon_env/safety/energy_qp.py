"""What the safety QP does with energy rows: count them binding, and put the other rows
first when a UAV's part is infeasible with its energy row.

:func:`count_energy` counts the robot-steps whose input the QP changed while the energy
row bound at the solution (``SafetyStats.energy_interventions``).

When a UAV's part of the QP has no solution with its energy row (the row alone is
feasible below the speed cap, but not always together with the walls, or on a station's
disc where it has no feasibility argument), :func:`relax_energy` solves that part again
without the energy row: the collision rows, the walls and altitude layer and the speed
row are all kept, so a collision or a wall is never given up for energy. The input it
aims at is the one the energy row asks for: on a station's disc braking (a slow UAV
charges there), elsewhere the corner of the box farthest along ``-a`` of the energy row
(towards the station, braking its drain). Every relaxed robot-step is counted,
``SafetyStats.energy_relaxed`` off the stations' discs (where the row's promise would be
at stake) and ``energy_relaxed_pad`` on them; only a part that has no solution even then
is braked.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .osqp_qp import OSQPSolver

__all__ = ["count_energy", "relax_energy"]

#: the :class:`.filter.SafetyFilter` whose rows these helpers read (the filter imports them)
SafetyFilter = Any

F = NDArray[np.float64]


def count_energy(sf: Any, x: F, changed: NDArray[np.int64]) -> None:
    """Count the ``changed`` robots whose energy row binds at the solution ``x`` (``sf``:
    the :class:`heatmon_env.safety.filter.SafetyFilter`)."""
    rows = sf._en_rows[np.isin(sf._row_robot[sf._en_rows], changed)]
    if rows.size:
        lhs = sf.A_cbf[rows] @ x
        b = sf.b_cbf[rows]
        sf.stats.energy_interventions += int(np.count_nonzero(
            lhs >= b - 1e-6 * (1.0 + np.abs(b))))


def relax_energy(sf: Any, x: F, x_nom: F, failed: list[int]) -> tuple[F, list[int]]:
    """The parts of the ``failed`` robots that have an energy row solved without it.

    Parameters
    ----------
    sf : heatmon_env.safety.filter.SafetyFilter
        Its rows ``A_cbf``, ``b_cbf`` hold the current state's (the filter calls this; it
        is not imported here, which would be a cycle).
    x, x_nom : ndarray, shape (n_var,)
        The QP's variables so far and the nominal ones.
    failed : list of int
        Robots whose part has no solution.

    Returns
    -------
    x : ndarray
        With the relaxed robots' parts replaced.
    failed : list of int
        The robots still without a solution (none of them has an energy row, or OSQP
        failed without it too).
    """
    en = sf._en_rows
    en_robot = sf._row_robot[en]
    relax = [j for j in failed if j in en_robot]
    if not relax:
        return x, failed
    table, team = sf.table, sf.team
    b = np.where(np.isin(sf._row_robot, relax), sf.b_cbf, np.inf)
    goal = x_nom.copy()
    pr = table.energy
    brake = team.brake()
    pad = 0
    for j in relax:
        r = en[en_robot == j][0]
        sl = table.variables(j)
        b[r] = np.inf
        rel = team.p[j, :2] - pr.stations
        a = sf.A_cbf[r, sl]
        scale = float(np.max(np.abs(a) / table.box[sl]))
        on_disc = bool(np.any(np.einsum("sk,sk->s", rel, rel) <= pr.radii**2))
        pad += on_disc
        box = table.box[sl]
        aim = brake[j, :sl.stop - sl.start] if on_disc or scale <= 0 else -a / scale
        goal[sl] = np.clip(aim, -box, box)
    mask = np.isin(sf._flat_robot, relax)
    rows = np.isfinite(b)
    if np.all(sf.A_cbf[rows] @ goal <= b[rows]):
        sol = goal  # the goal itself keeps every other row: it is the solution
    else:
        if sf._osqp is None:
            sf._osqp = OSQPSolver(table)
        sf.stats.osqp_solves += 1
        sol = sf._osqp.solve(sf.A_cbf, b, goal)
        if sol is None:
            return x, failed
    x = x.copy()
    x[mask] = sol[mask]
    sf.stats.energy_relaxed += len(relax) - pad
    sf.stats.energy_relaxed_pad += pad
    return x, [j for j in failed if j not in relax]
