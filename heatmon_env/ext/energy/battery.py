"""Batteries: drain, charging at stations, and robots that run out (``energy:`` section).

The model (``docs/extensions.md``, "Batteries and charging"), per robot j with energy
``E_j`` in ``[0, capacity]``:

* UAV drain ``P = p_hover + c_v ||v||^2``; over one physics step with the acceleration
  ``u`` held (26) it is integrated exactly:
  ``int_0^dt ||v + u t||^2 dt = ||v||^2 dt + (v . u) dt^2 + ||u||^2 dt^3 / 3``
  (:func:`uav_drain`);
* UGV drain ``P = p_idle + c_v ||v_P||``; on the arc of (29) the speed of the point P is
  constant over the step (:func:`ugv_drain`);
* charging: a robot whose tracked point is within a station's radius (planar) and whose
  speed is at most ``charge_speed`` at the start of the step gains ``charge_rate dt``
  instead (the pad powers it), capped at ``capacity`` (:func:`charge`);
* a robot whose energy reaches 0 is *absent* from then on: it is parked at
  :data:`ABSENT_POSITION`, far outside the area, at rest and never moves again, so that
  the heats (Gaussian coverage (6)), the others' safety rows and the others' policies no
  longer see it; the monitor ignores it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ...robots import Team, saturate
from ...scenario import Scenario

__all__ = ["ABSENT_POSITION", "Battery", "charge", "in_station", "mask_absent", "period_hooks",
           "uav_drain", "ugv_drain"]

F = NDArray[np.float64]
#: where an absent robot is parked [m]: far enough that exp(-l^2 / (2 sigma^2)) is 0
ABSENT_POSITION = np.array([-1.0e3, -1.0e3, 0.0])


def uav_drain(v: F, u: F, dt: float, p_hover: float, c_v: float) -> F:
    """Energy a UAV spends over ``dt`` with acceleration ``u`` held, from velocity ``v``.

    ``int_0^dt (p_hover + c_v ||v + u t||^2) dt``; ``v``, ``u`` of shape (..., 3).
    """
    vv = np.einsum("...i,...i->...", v, v)
    vu = np.einsum("...i,...i->...", v, u)
    uu = np.einsum("...i,...i->...", u, u)
    return p_hover * dt + c_v * (vv * dt + vu * dt**2 + uu * dt**3 / 3.0)


def ugv_drain(speed: F, dt: float, p_idle: float, c_v: float) -> F:
    """Energy a UGV spends over ``dt`` at the (constant) speed of its point P."""
    return (p_idle + c_v * np.asarray(speed, float)) * dt


def charge(e: F, dt: float, rate: float, capacity: float) -> F:
    """The level after charging for ``dt`` at ``rate``, capped at ``capacity``."""
    return np.minimum(e + rate * dt, capacity)


def in_station(p: F, stations: F, radii: F) -> NDArray[np.bool_]:
    """Whether each planar position (N, >= 2) lies within some station's radius."""
    d = p[:, None, :2] - stations[None, :, :]
    return np.any(np.einsum("nsk,nsk->ns", d, d) <= radii[None, :] ** 2, axis=1)


def _uav_spend(team: Team, g, v0: F, u: F, dt: float, e) -> F:
    ug = saturate(u[g], team.limits.a_max[g, None])  # (25)
    return uav_drain(v0[g], ug, dt, e.uav_power.p_hover, e.uav_power.c_v)


def _ugv_spend(team: Team, g, v0: F, u: F, dt: float, e) -> F:
    return ugv_drain(np.linalg.norm(team.v[g], axis=1), dt, e.ugv_power.p_idle, e.ugv_power.c_v)


#: the energy one physics step costs, per robot kind (the ``energy:`` section's power models)
_DRAIN = {"uav": _uav_spend, "ugv": _ugv_spend}


class Battery:
    """The batteries of a team, advanced with the physics steps.

    Parameters
    ----------
    scenario : Scenario
        With an ``energy`` section.
    team : Team
    """

    def __init__(self, scenario: Scenario, team: Team) -> None:
        e = scenario.energy
        if e is None:
            raise ValueError("energy: the scenario has no energy section")
        self.cfg = e
        self.team = team
        self.n = team.n
        self.capacity = float(e.capacity)
        self.reserve = float(e.reserve)
        self.stations = np.array([s.position for s in e.stations], float).reshape(-1, 2)
        self.radii = np.array([s.radius for s in e.stations], float)
        self.initial = np.broadcast_to(np.asarray(e.initial, float), (self.n,)).copy()
        self.E = self.initial.copy()  #: (N,) energy [J]; the safety rows read this array
        self.present = np.ones(self.n, bool)  #: (N,) still in the team
        self.charging = np.zeros(self.n, bool)  #: (N,) charged in the last physics step
        self.charges = np.zeros(self.n, int)  #: (N,) charging sessions begun since reset
        self.min_energy = self.E.copy()  #: (N,) lowest level since reset
        self.died_at = np.full(self.n, np.nan)  #: (N,) time of running out [s]
        self.newly_absent: list[int] = []  #: robots that ran out in the last period

    @classmethod
    def of(cls, scenario: Scenario, team: Team, safety=None) -> Battery | None:
        """The team's batteries (None without an ``energy`` section), their energies and
        presence shared with the safety filter's rows."""
        if scenario.energy is None:
            return None
        b = cls(scenario, team)
        if safety is not None:
            safety.attach_battery(b.E, b.present)
        return b

    def reset_into(self, start: dict[str, F], stats) -> None:
        """:meth:`reset`, then the start's margins into ``start`` and the summary into the
        safety ``stats``."""
        self.reset()
        start["energy"] = self.margin()
        stats.battery = self.summary()

    def end_period(self, cp: F, stats) -> None:
        """After a control period: absent robots' curves held, the summary into ``stats``."""
        self.hold_absent(cp)
        stats.battery = self.summary()

    def reset(self) -> None:
        """Every battery at its initial level, every robot present."""
        self.E[:] = self.initial
        self.present[:] = True
        self.charging[:] = False
        self.charges[:] = 0
        self.min_energy[:] = self.E
        self.died_at[:] = np.nan
        self.newly_absent = []

    @property
    def absent(self) -> NDArray[np.bool_]:
        return ~self.present

    def zero_absent(self, u: F) -> None:
        """Absent robots get no input (in place)."""
        u[~self.present] = 0.0

    def step(self, p0: F, v0: F, u: F, dt: float) -> None:
        """Advance every present robot's battery over one physics step that started at
        positions ``p0`` and velocities ``v0`` (N, 3) with inputs ``u`` (the filtered ones;
        a UAV's is saturated here as in (25)); the team already holds the state after it.
        Call :meth:`remove_depleted` after measuring."""
        team, e = self.team, self.cfg
        slow = np.linalg.norm(v0, axis=1) <= e.charge_speed
        live = self.present
        at = in_station(p0, self.stations, self.radii) & slow & live
        spend = np.zeros(self.n)
        for pl, g in team.groups:  # each kind's power model
            spend[g] = _DRAIN[pl.kind](team, g, v0, u, dt, e)
        self.charges[at & ~self.charging] += 1
        self.charging[:] = at
        new = np.where(at, charge(self.E, dt, e.charge_rate, self.capacity), self.E - spend)
        self.E[live] = np.maximum(new[live], 0.0)
        np.minimum(self.min_energy, self.E, out=self.min_energy)

    def remove_depleted(self, t: float) -> None:
        """Every present robot whose energy is 0 leaves the team (at time ``t``)."""
        for j in np.flatnonzero(self.present & (self.E <= 0.0)):
            self.remove(int(j), t)

    def remove(self, j: int, t: float) -> None:
        """Robot j leaves the team: parked far away at rest, its energy 0."""
        self.present[j] = False
        self.charging[j] = False
        self.E[j] = 0.0
        self.died_at[j] = t
        self.newly_absent.append(j)
        team = self.team
        team.p[j] = ABSENT_POSITION
        team.v[j] = 0.0
        team.theta[j] = 0.0

    def hold_absent(self, cp: F, new_period: bool = False) -> None:
        """Absent robots' curves (N, 4, 3) held at the parking place (in place)."""
        if new_period:
            self.newly_absent = []
        cp[~self.present] = ABSENT_POSITION

    def period(self, n_sub: int, t0: float, dt: float) -> _Period:
        """The hooks of one control period run step by step (:meth:`World._step_loop`)."""
        return _Period(self, n_sub, t0, dt)

    def margin(self) -> F:
        """Per robot, ``E - reserve`` outside every station and inf inside one or when
        absent: the energy safe set is violated where it is < 0."""
        inside = in_station(self.team.p, self.stations, self.radii)
        out = np.where(inside | ~self.present, np.inf, self.E - self.reserve)
        return out

    def summary(self) -> dict:
        """Since reset: lowest level, charging sessions, robots that ran out (and when)."""
        return {"min_energy": float(self.min_energy.min()),
                "min_energy_per_robot": self.min_energy.tolist(),
                "charges": self.charges.tolist(),
                "depleted": [int(j) for j in np.flatnonzero(~self.present)],
                "died_at": [None if np.isnan(x) else float(x) for x in self.died_at]}


def mask_absent(measured: dict[str, F], pairs: NDArray[np.int64], n_zones: int,
                present: NDArray[np.bool_]) -> dict[str, F]:
    """The monitor's distances (:meth:`heatmon_env.safety.monitor.Monitor.measure`, shape
    (steps, elements)) with every element of an absent robot set to inf (not measured);
    ``present`` (steps, N) says who was in the team at the end of each step."""
    out = dict(measured)
    if "collision" in out:
        ok = present[:, pairs[:, 0]] & present[:, pairs[:, 1]]
        out["collision"] = np.where(ok, out["collision"], np.inf)
    out["boundary"] = np.where(present, out["boundary"], np.inf)
    if "no_fly" in out:
        out["no_fly"] = np.where(np.repeat(present, n_zones, axis=1), out["no_fly"], np.inf)
    return out


def period_hooks(battery: Battery | None, n_sub: int, t0: float,
                 dt: float) -> _Period | _NoPeriod:
    """The hooks of one control period run step by step; no-ops without batteries."""
    return battery.period(n_sub, t0, dt) if battery is not None else _NoPeriod()


class _NoPeriod:
    """No batteries: the step-by-step period as it is."""

    def before(self, u: F) -> None:
        pass

    def inputs(self, u: F) -> F:
        return u

    def after(self, k: int, u: F, mid: F) -> None:
        pass

    def measured(self, measured: dict[str, F], monitor) -> dict[str, F]:
        return measured


class _Period:
    """What a battery does within one control period of ``n_sub`` physics steps."""

    def __init__(self, battery: Battery, n_sub: int, t0: float, dt: float) -> None:
        self.b, self.t0, self.dt = battery, t0, dt
        n = battery.n
        self.present = np.ones((n_sub, n), bool)  # at the end of each physics step
        self.margin = np.zeros((n_sub, n))  # E - reserve outside the stations
        self.p0 = self.v0 = None

    def before(self, u: F) -> None:
        """Before the safety filter: absent robots get no input; the state is kept."""
        self.b.zero_absent(u)
        self.p0, self.v0 = self.b.team.p.copy(), self.b.team.v.copy()

    def inputs(self, u: F) -> F:
        """The filtered inputs, absent robots' zeroed (in place)."""
        self.b.zero_absent(u)
        return u

    def after(self, k: int, u: F, mid: F) -> None:
        """After physics step k: drain or charge, measure, remove the depleted."""
        b = self.b
        b.step(self.p0, self.v0, u, self.dt)
        self.margin[k] = b.margin()
        b.remove_depleted(self.t0 + (k + 1) * self.dt)
        self.present[k] = b.present
        mid[~b.present] = ABSENT_POSITION

    def measured(self, measured: dict[str, F], monitor) -> dict[str, F]:
        """The monitor's distances without the absent robots, plus the energy margins."""
        out = mask_absent(measured, monitor.pairs, len(monitor.zones_d), self.present)
        out["energy"] = self.margin
        return out
