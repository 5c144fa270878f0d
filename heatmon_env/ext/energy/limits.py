"""What the energy barrier needs of a scenario, in closed form: the numbers behind the
``energy:`` section's checks (:mod:`heatmon_env.scenario_energy`) and the safety rows
(:mod:`heatmon_env.safety.energy_row`).

Every function takes plain numbers; ``docs/extensions.md`` ("Batteries and charging",
"Limits") derives them:

* :func:`alpha`: the braking acceleration ``alpha = ALPHA_FRACTION a_max e_m`` of the
  energy gap's barrier;
* :func:`start_energy`: the least energy a UAV at rest may start with, ``reserve + e_m
  d_s + p_hover^2 / (2 alpha)`` (its barrier ``h >= 0``);
* :func:`speed_envelope`: the largest planar speed up to which the energy row is feasible
  in the input box everywhere outside a station, and :func:`speed_cap`, the planar speed
  the speed row keeps (``min(sqrt(2) v_xy_max, SPEED_CAP_FRACTION s_bar)``);
* :func:`radial_gap_rate`: the gap's rate ``g_dot`` of a UAV flying straight home at a
  speed, at a station's edge (it must be > 0 at the cap);
* :func:`altitude_layers`: one altitude layer per UAV, at least ``safety_distance +
  LAYER_CLEARANCE`` apart, so that no two UAVs (nor a UAV and a ground robot) can meet, each
  at least :func:`layer_thickness` thick, so that its two walls never ask for contrary
  inputs.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np

__all__ = ["ALPHA_FRACTION", "DELTA_FRACTION", "LAYER_CLEARANCE", "SPEED_CAP_FRACTION",
           "SPEED_GAIN", "alpha", "altitude_layers", "layer_thickness", "radial_gap_rate",
           "rho_min", "speed_cap", "speed_envelope", "start_energy"]

#: the station distance is smoothed as sqrt(d^2 + delta^2), delta = DELTA_FRACTION * radius
DELTA_FRACTION = 0.5
#: alpha of the energy gap's braking barrier, as a fraction of a_max e_m
ALPHA_FRACTION = 0.1
#: altitude layers are safety_distance + this apart [m]: room for the walls' rounding
LAYER_CLEARANCE = 0.05
#: the speed cap stays this fraction below the energy row's envelope
SPEED_CAP_FRACTION = 0.98
#: the speed row's class-K gain, in units of a_max / cap
SPEED_GAIN = 4.0
_SPEED_STEP = 0.01  # [m/s] of the envelope's scan
_SPEED_MAX = 50.0  # [m/s]: the envelope is reported as at most this


def alpha(a_max: float, e_m: float) -> float:
    """The braking acceleration of the energy gap's barrier [J/s^2]."""
    return ALPHA_FRACTION * a_max * e_m


def rho_min() -> float:
    """The least ``||n|| = d / sqrt(d^2 + delta^2)`` outside a station (at its edge)."""
    return 1.0 / math.hypot(1.0, DELTA_FRACTION)


def smoothed_edge(radius: float) -> float:
    """``d0 = sqrt(R^2 + delta^2)``: the smoothed distance of a station's edge [m]."""
    return math.hypot(radius, DELTA_FRACTION * radius)


def start_energy(xy: Sequence[float], stations: np.ndarray, radii: np.ndarray,
                 reserve: float, e_m: float, p_hover: float, a_max: float) -> float:
    """The least energy with which a UAV at rest at planar ``xy`` is in the energy row's
    safe set: ``reserve + e_m min_s d_s + p_hover^2 / (2 alpha)``.

    At rest ``h = sqrt(2 alpha g) - p_hover`` for the best station's gap ``g = E - reserve
    - e_m d_s``, so ``h >= 0`` iff ``g >= p_hover^2 / (2 alpha)``.
    """
    st = np.asarray(stations, float).reshape(-1, 2)
    r = np.asarray(radii, float)
    dl = DELTA_FRACTION * r
    d_s = np.sqrt(np.sum((st - np.asarray(xy, float)[:2]) ** 2, axis=1) + dl**2) \
        - np.sqrt(r**2 + dl**2)
    return float(reserve + e_m * d_s.min() + p_hover**2 / (2.0 * alpha(a_max, e_m)))


@functools.lru_cache(maxsize=256)
def speed_envelope(a_max: float, e_m: float, c_v: float, radius: float) -> float:
    """The largest planar speed ``s_bar`` such that at every speed up to it, in every
    direction and everywhere outside a station of ``radius``, the energy row is feasible
    in the box ``|u_k| <= a_max``.

    Where ``h >= 0`` the row's right-hand side is at least ``-alpha - e_m c``, and the
    least left-hand side over the box is ``-a_max ||e||_1 <= -a_max ||e||_2`` with ``e =
    2 c_v v + e_m n``. In the frame of ``n`` (``v = s (cos t, sin t)``, ``||n|| = rho``):
    ``||e||_2^2 = (2 c_v s cos t + e_m rho)^2 + (2 c_v s sin t)^2`` and ``e_m c = K s^2``
    with ``K = e_m (1 - rho^2 cos^2 t) / d~``. The row is feasible while ``f = a_max
    ||e||_2 - K s^2 - alpha >= 0`` (``f > 0`` at rest). This scans the speeds upward in
    steps of ``_SPEED_STEP`` (far finer than the dip of ``||e||`` where braking and
    homing cancel, about ``0.1 e_m / c_v`` wide) over a grid of headings ``t`` and
    smoothed distances ``d~ >= d0`` (``rho = sqrt(d~^2 - delta^2) / d~``), from the
    closed-form bound below which every state passes (``||e|| >= e_m rho_min - 2 c_v s``,
    ``c <= s^2 / d0``), then bisects the first failing step. A vertical speed only adds to
    ``||e||``.
    """
    d0 = smoothed_edge(radius)
    dl = DELTA_FRACTION * radius
    al = alpha(a_max, e_m)
    t = np.linspace(0.0, np.pi, 121)[:, None, None]
    d = (d0 * np.geomspace(1.0, 100.0, 40))[None, :, None]
    rho = np.sqrt(d**2 - dl**2) / d
    K = e_m * (1.0 - rho**2 * np.cos(t) ** 2) / d

    def ok(s: np.ndarray) -> np.ndarray:
        s = s[None, None, :]
        e2 = (2 * c_v * s * np.cos(t) + e_m * rho) ** 2 + (2 * c_v * s * np.sin(t)) ** 2
        return np.all(a_max * np.sqrt(e2) >= al + K * s**2, axis=(0, 1))

    # below the closed-form bound every state is feasible (||e|| >= e_m rho_min - 2 c_v s,
    # c <= s^2 / d0): scan from there
    A, B, C = e_m / d0, 2.0 * a_max * c_v, al - a_max * e_m * rho_min()
    base = max(0.0, (-B + math.sqrt(B * B - 4 * A * C)) / (2 * A)) if C < 0 else 0.0
    chunk = _SPEED_STEP * np.arange(1, 26)
    while base < _SPEED_MAX:
        good = ok(base + chunk)
        if not good.all():
            first = int(np.argmin(good))
            lo, hi = base + (chunk[first - 1] if first else 0.0), base + chunk[first]
            for _ in range(20):  # bisection in the first failing step
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if ok(np.array([mid]))[0] else (lo, mid)
            return lo
        base += chunk[-1]
    return _SPEED_MAX


def speed_cap(v_xy_max: float, envelope: float) -> float:
    """The planar speed the speed row keeps: the robot's largest planar speed
    ``sqrt(2) v_xy_max`` (its limit is per component), at most ``SPEED_CAP_FRACTION`` of the
    energy row's envelope."""
    return min(math.sqrt(2.0) * v_xy_max, SPEED_CAP_FRACTION * envelope)


def radial_gap_rate(speed: float, e_m: float, p_hover: float, c_v: float) -> float:
    """``g_dot`` of a UAV flying straight home at ``speed`` at a station's edge:
    ``-p_hover - c_v s^2 + e_m rho_min s``. Where it is <= 0 at the speed cap, a UAV at the
    cap heading home with a small gap needs to speed up, which the speed row forbids."""
    return -p_hover - c_v * speed**2 + e_m * rho_min() * speed


def layer_thickness(a_max: float, gamma: float, cubic: bool = True) -> float:
    """The least thickness of an altitude layer whose two braking walls (``alpha =
    a_max``, gain ``gamma``) are always jointly feasible.

    Moving up at the speed the upper wall allows (``h_hi = 0``) with ``q = sqrt(2 alpha
    g)``, the upper wall asks ``u_z <= -alpha`` as ``q_hi -> 0``, while the lower wall lets
    the UAV brake that motion at most at ``alpha w / q_lo + kappa(h_lo)``, ``h_lo >= q_lo =
    sqrt(2 alpha t)``: the two hold together when ``kappa(sqrt(2 alpha t)) >= alpha``,
    ``t >= (alpha / gamma)^(2/3) / (2 alpha)`` (cubic) or ``alpha / (2 gamma^2)`` (linear);
    then at every state of the layer some ``u_z`` with ``v_z u_z <= 0`` keeps both walls.
    """
    return ((a_max / gamma) ** (2.0 / 3.0) if cubic else a_max / gamma**2) / (2.0 * a_max)


def altitude_layers(starts_z: Sequence[float], floor: float, ceiling: float,
                    gap: float, thick_min: float = 0.0) -> list[tuple[float, float]] | str:
    """The automatic altitude layers of ``len(starts_z)`` UAVs: ``[floor, ceiling]`` cut
    into equal layers ``gap`` apart, the lowest to the UAV that starts lowest (ties in
    the given order); returns a one-line reason instead when they do not fit with each at
    least ``thick_min`` thick."""
    n = len(starts_z)
    height = ceiling - floor
    thick = (height - (n - 1) * gap) / n
    if thick < thick_min - 1e-9:
        most = max(math.floor((height + gap) / (thick_min + gap) + 1e-9), 0)
        return (f"{n} UAVs need {n - 1} gaps of {gap:g} m between their altitude layers,"
                f" each layer {thick_min:.3g} m thick or more, more than the {height:g} m of"
                f" height in [{floor:g}, {ceiling:g}] (at most {most} UAV{'s' * (most != 1)})")
    order = sorted(range(n), key=lambda j: (starts_z[j], j))
    out: list[tuple[float, float]] = [(0.0, 0.0)] * n
    for rank, j in enumerate(order):
        lo = floor + rank * (thick + gap)
        out[j] = (lo, min(lo + thick, ceiling))
    return out
