"""Random valid scenarios and adversarial references, to test the safety layer at scale.

:func:`random_scenario` draws a scenario mapping from a numpy generator: 2-5 robots
(UAVs and UGVs mixed, every one with the default safety layer, ``gamma_braking`` at most
the limit of its ``a_max``), 0-2 no-fly zones,
random limits, and start positions that are valid (inside the area, outside every
zone, at least the safety distance apart). :func:`reference_plan` draws one of
:data:`PATTERNS` and returns, per control period, every robot's reference curve:
random Bezier curves, random velocities, or adversarial motions that need the safety
layer (converge to one point, swap places, chase, fly in parallel while closing in,
head-on pairs, into the walls, into the zones). ``tests/test_safety_scale.py`` and
``bench/safety_scale.py`` run them and count the violations that
:mod:`heatmon_env.safety.monitor` measures.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import bezier
from ..scenario import load_scenario
from ..scenario_safety import gamma_braking_limit

__all__ = ["PATTERNS", "StressResult", "random_scenario", "reference_plan", "run_scenario"]

F = NDArray[np.float64]
PATTERNS = ("bezier", "velocity", "converge", "swap", "chase", "parallel", "head_on",
            "walls", "zones")
Plan = Callable[[int, F], F]  #: (period k, positions (N, 3)) -> control points (N, 4, 3)


def random_scenario(rng: np.random.Generator, n_range: tuple[int, int] = (2, 5),
                    p_ugv: float = 0.3, max_zones: int = 2, steps: int = 60,
                    size: tuple[float, float] = (2.5, 5.0),
                    safety: dict[str, Any] | None = None) -> dict[str, Any]:
    """A random valid scenario mapping (for :func:`heatmon_env.load_scenario`).

    Parameters
    ----------
    rng : numpy.random.Generator
    n_range : (int, int)
        Inclusive range of the number of robots.
    p_ugv : float
        Probability of each robot being a UGV.
    max_zones : int
        Up to this many no-fly zones.
    steps : int
        Episode length in control periods (0.05 s).
    size : (float, float)
        Range of the area's sides ``l_x``, ``l_y`` [m] (``l_z`` in [1.5, 3]).
    safety : dict, optional
        ``SafetyConfig`` options of every robot (default: the defaults).
    """
    for _ in range(1000):
        n = int(rng.integers(n_range[0], n_range[1] + 1))
        lx, ly, lz = rng.uniform(*size), rng.uniform(*size), rng.uniform(1.5, 3.0)
        d_safe = float(rng.uniform(0.3, 0.6))
        zones = []
        for _ in range(int(rng.integers(0, max_zones + 1))):
            r = float(rng.uniform(0.25, 0.7))
            zones.append({"center": [float(rng.uniform(r, lx - r)), float(rng.uniform(r, ly - r))],
                          "radius": r, "covers_pois": True})
        kinds = ["ugv" if rng.random() < p_ugv else "uav" for _ in range(n)]
        starts = _valid_starts(rng, n, (lx, ly, lz), zones, d_safe, kinds)
        if starts is not None:
            break
    else:  # pragma: no cover - the ranges above always leave room
        raise RuntimeError("no valid start positions found")
    robots = []
    for kind, start in zip(kinds, starts):
        if kind == "uav":
            robots.append({"kind": "uav", "start": start, "a_max": float(rng.uniform(1.0, 3.0)),
                           "v_xy_max": float(rng.uniform(0.5, 1.0)),
                           "v_z_max": float(rng.uniform(0.3, 1.0))})
        else:
            robots.append({"kind": "ugv", "start": start, "v_max": float(rng.uniform(0.3, 0.7)),
                           "omega_max": float(rng.uniform(1.0, 2.0)),
                           "b": float(rng.uniform(0.2, 0.4))})
    for r in robots:
        r["safety"] = dict(safety or {})
        if r["kind"] == "uav" and "gamma_braking" not in r["safety"]:  # the accepted range
            r["safety"]["gamma_braking"] = min(1.0, gamma_braking_limit(
                r["a_max"], r["safety"].get("class_k", "cubic")))
    return {"name": "stress", "area": {"lx": lx, "ly": ly, "lz": lz}, "duration": 0.05 * steps,
            "safety_distance": d_safe, "no_fly_zones": zones, "robots": robots,
            "pois": {"positions": [[lx / 2, ly / 2]], "xi0": 1.0}}


def _valid_starts(rng, n, size, zones, d_safe, kinds) -> list[list[float]] | None:
    """Start positions inside the area, outside the zones, >= D (+ 5 cm) apart."""
    lx, ly, lz = size
    pts: list[F] = []
    for _ in range(400):
        j = len(pts)
        if j == n:
            break
        p = np.array([rng.uniform(0.05, lx - 0.05), rng.uniform(0.05, ly - 0.05),
                      rng.uniform(0.1, min(1.5, lz - 0.05)) if kinds[j] == "uav" else 0.0])
        if any(np.hypot(*(p[:2] - z["center"])) < z["radius"] + 0.05 for z in zones):
            continue
        if any(np.linalg.norm(p - q) < d_safe + 0.05 for q in pts):
            continue
        pts.append(p)
    if len(pts) < n:
        return None
    return [[float(p[0]), float(p[1]), float(p[2] if k == "uav" else rng.uniform(-np.pi, np.pi))]
            for p, k in zip(pts, kinds)]


def reference_plan(rng: np.random.Generator, scenario, pattern: str | None = None) -> Plan:
    """Every robot's reference curve per control period, for one of :data:`PATTERNS`.

    Parameters
    ----------
    rng : numpy.random.Generator
    scenario : Scenario
        The validated scenario (area, zones, limits, horizon).
    pattern : str, optional
        One of :data:`PATTERNS`; drawn from ``rng`` when None.

    Returns
    -------
    callable
        ``plan(k, p) -> control_points (N, 4, 3)`` for period k with the robots at ``p``.
    """
    pattern = pattern or str(rng.choice(PATTERNS))
    if pattern not in PATTERNS:
        raise ValueError(f"pattern: must be one of {PATTERNS}, got {pattern!r}")
    sc = scenario
    n, T = len(sc.robots), sc.horizon
    hi = np.array([sc.area.lx, sc.area.ly, sc.area.lz])
    uav = np.array([r.kind == "uav" for r in sc.robots])
    vmax = np.array([[r.v_xy_max, r.v_xy_max, r.v_z_max] if r.kind == "uav" else
                     [r.v_max, r.v_max, 0.0] for r in sc.robots])
    speed = rng.uniform(0.6, 1.0, n)[:, None] * vmax  # per axis
    zones = np.array([z.center for z in sc.no_fly_zones], float).reshape(-1, 2)
    flip = int(rng.integers(10, 30))

    def toward(p: F, target: F) -> F:
        d = target - p
        d[~uav, 2] = 0.0
        nrm = np.linalg.norm(d, axis=1, keepdims=True)
        return np.clip(d / np.maximum(nrm, 1e-9) * np.max(speed, axis=1, keepdims=True),
                       -speed, speed)

    def straight(p: F, v: F) -> F:
        return bezier.constant_velocity(p, v, T)

    start = np.array([r.start if r.kind == "uav" else [*r.start[:2], 0.0]
                      for r in sc.robots], float)
    if pattern == "bezier":
        curves = rng.uniform(0.0, hi, (200, n, 4, 3))
        return lambda k, p: curves[(k // flip) % 200]
    if pattern == "velocity":
        vels = rng.uniform(-1.0, 1.0, (200, n, 3)) * speed
        return lambda k, p: straight(p, vels[(k // flip) % 200])
    if pattern == "converge":
        point = rng.uniform(0.2, 0.8, 3) * hi
        return lambda k, p: straight(p, toward(p, np.broadcast_to(point, p.shape).copy()))
    if pattern == "swap":
        perm = np.roll(np.arange(n), int(rng.integers(1, n)) if n > 1 else 0)
        return lambda k, p: straight(p, toward(p, start[perm]))
    if pattern == "chase":
        prey = np.roll(np.arange(n), -1)
        wall = rng.uniform(-1.0, 1.0, 3) * speed[-1]

        def chase(k: int, p: F) -> F:
            v = toward(p, p[prey])
            v[-1] = wall
            return straight(p, v)
        return chase
    if pattern == "parallel":
        lateral = rng.uniform(0.3, 0.6) * np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
        axis = int(rng.integers(0, 2))

        def parallel(k: int, p: F) -> F:
            v = np.zeros((n, 3))
            v[:, axis] = (1.0 if (k // flip) % 2 == 0 else -1.0)
            v[:, 1 - axis] = lateral
            return straight(p, np.clip(v * speed, -speed, speed))
        return parallel
    if pattern == "head_on":
        partner = np.arange(n) ^ 1
        partner[partner >= n] = 0
        return lambda k, p: straight(p, toward(p, p[partner]))
    if pattern == "zones" and len(zones):
        which = rng.integers(0, len(zones), n)
        target = np.column_stack([zones[which], np.full(n, 0.5)])
        return lambda k, p: straight(p, toward(p, target))
    # walls (and zones without zones): straight at a wall, floor or ceiling
    dirs = rng.normal(size=(n, 3))
    dirs[:, 2] *= 0.5
    return lambda k, p: straight(p, np.clip(np.sign(dirs) * speed * np.abs(dirs) * 3, -speed,
                                            speed))


@dataclass
class StressResult:
    """What one stress scenario measured (from the true states, :mod:`.monitor`)."""

    seed: int
    pattern: str
    kinds: list[str]
    zones: int
    safety_distance: float
    steps: int  #: physics steps
    violations: dict[str, int] = field(default_factory=dict)
    min_distance: dict[str, float] = field(default_factory=dict)
    failures: int = 0  #: robot-steps without a QP solution (least violation or brake)
    coupled_solves: int = 0
    interventions: int = 0  #: robot-steps whose input the QP changed
    robot_steps: int = 0  #: physics steps times safety-enabled robots
    wall_time: float = 0.0


def run_scenario(seed: int, steps: int = 60, pattern: str | None = None, fused: bool = False,
                 coupled: bool = True, sparse_after: int | None = None,
                 **scenario_options: Any) -> StressResult:
    """Draw scenario ``seed`` (:func:`random_scenario`), run its references, measure.

    Parameters
    ----------
    seed : int
        Seeds the generator of the scenario, its references and the episode.
    steps : int
        Control periods.
    pattern : str, optional
        One of :data:`PATTERNS`; ``PATTERNS[seed % len(PATTERNS)]`` when None.
    fused : bool
        Let a team of UAVs run its fused periods (slower to build); otherwise every
        period runs step by step (the same results, ``tests/test_speed_paths.py``).
    coupled : bool
        The coupled fallback (``SafetyFilter.coupled_fallback``); off, a robot whose
        own part is infeasible brakes at once.
    sparse_after : int, optional
        The world's ``sparse_after`` (with ``fused``: 0 runs every UAV team on the
        neighbour period, :mod:`heatmon_env.period_sparse`); its default when None.
    **scenario_options
        Passed to :func:`random_scenario`.
    """
    from ..world import World  # the world imports the safety layer

    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    sc = load_scenario(random_scenario(rng, steps=steps, **scenario_options))
    pattern = pattern or PATTERNS[seed % len(PATTERNS)]
    world = World(sc) if sparse_after is None else World(sc, sparse_after=sparse_after)
    world.reset(rng)
    world._fused = world._fused and fused
    world.safety.coupled_fallback = coupled
    plan = reference_plan(rng, sc, pattern)
    for k in range(steps):
        world.step(plan(k, world.team.p.copy()))
    st = world.safety.stats
    return StressResult(
        seed=seed, pattern=pattern, kinds=[r.kind for r in sc.robots],
        zones=len(sc.no_fly_zones), safety_distance=float(sc.safety_distance),
        steps=steps * sc.n_substeps, violations=dict(st.violations),
        min_distance=dict(st.min_distance), failures=st.failures,
        coupled_solves=st.coupled_solves, interventions=st.interventions,
        robot_steps=steps * sc.n_substeps * len(world.safety.robots),
        wall_time=time.perf_counter() - t0)
