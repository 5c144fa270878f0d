"""Sampled-data margins: each barrier row holds over the physics step its input is held for.

The rows of :mod:`.rows` are continuous-time conditions ``h_dot >= -kappa(h)``, imposed at
the start of each physics step dt; the plant then runs with the input held over dt. These
tightenings make one held step keep ``h >= 0`` (the derivation is in ``docs/model.md``,
"Sampled data"):

* :func:`held_class_k`: the class-K term capped so that one step cannot spend more than a
  fraction of h, ``kappa dt (stretch) <= h`` (an Euler condition; for the braking barriers
  ``stretch = 3 + alpha dt / q`` also covers the curvature of h over the step);
* :func:`slack_floor`: in a braking barrier, the slack ``alpha r / q`` of a pair that
  separates at rate ``r > 0`` is computed with q at least ``alpha dt``, so that one held
  step cannot turn it into a closing speed the barrier cannot brake;
* :func:`arc_margin`: a UGV's point P moves on an arc over a held step (its velocity turns
  with the heading), up to ``mu dt`` off the straight line its row sees; each UGV row
  ``a^T w <= b`` is tightened to ``a^T w <= b - mu ||a||``.

The first two leave a row unchanged wherever the continuous-time condition is accurate: the
cap acts only where ``kappa(h) dt`` is comparable to h, the floor only within
``alpha dt^2 / 2`` of the boundary; the arc margin applies to UGVs only. At the packaged
scenarios' settings none changes any QP solution. They take numpy arrays or CasADi
expressions, as the row equations do; ``dt = 0`` gives the continuous-time rows.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["EPS", "arc_margin", "held_braking_class_k", "held_class_k", "held_gain",
           "slack_floor"]

EPS = 1e-12  #: floor of the square roots that divide


def _symbolic(*xs) -> bool:
    return any(isinstance(x, (ca.SX, ca.MX, ca.DM)) for x in xs)


def _fmin(a, b):
    return ca.fmin(a, b) if _symbolic(a, b) else np.minimum(a, b)


def _fmax(a, b):
    return ca.fmax(a, b) if _symbolic(a, b) else np.maximum(a, b)


def held_class_k(k, h, dt: float, stretch=1.0):
    """The class-K term ``k = kappa(h)`` capped at ``h / (dt stretch)`` where ``h > 0``.

    Over a held step, ``h`` falls by about ``kappa(h) dt`` (times ``stretch`` with the
    curvature of the step): the cap keeps that below h. Where ``h <= 0`` the term is left
    as it is (a class-K function has the sign of h, and the cap would only demand more).
    """
    if dt <= 0.0:
        return k
    return _fmin(k, _fmax(h / (dt * stretch), 0.0))


def held_braking_class_k(k, h, q, alpha, dt: float):
    """A braking barrier's class-K term ``k = kappa(h)`` held over dt:
    :func:`held_class_k` with ``stretch = 3 + alpha dt / q``."""
    return held_class_k(k, h, dt, 3.0 + alpha * dt / _fmax(q, EPS))


def held_gain(gamma, dt: float):
    """A linear first-order gain ``gamma`` (``h_dot >= -gamma h``) held over dt: at most
    ``1 / (2 dt)``, so that one step spends at most half of h (a float, or an array of
    gains)."""
    if dt <= 0.0:
        return gamma
    return np.minimum(gamma, 0.5 / dt) if np.ndim(gamma) else min(float(gamma), 0.5 / dt)


def slack_floor(q, rate, alpha: float, dt: float):
    """The divisor of a braking barrier's slack ``alpha rate / q``: q itself while the pair
    closes (``rate <= 0``), at least ``alpha dt`` while it separates.

    A separating pair near its boundary (q small) is allowed any acceleration towards the
    other robot by the continuous-time row; held for dt, that acceleration reverses the
    motion. With q floored at ``alpha dt`` the allowed relative acceleration towards the
    other is at most ``rate / dt`` (plus the class-K term): the held step ends with the
    pair closing at no more than ``kappa dt``.
    """
    floor = alpha * dt + EPS
    if _symbolic(q, rate):
        return ca.if_else(rate > 0, ca.fmax(q, floor), ca.fmax(q, EPS))
    return np.where(rate > 0, np.maximum(q, floor), np.maximum(q, EPS))


def arc_margin(team, dt: float) -> np.ndarray:
    """Each robot's arc margin ``mu = w_max omega_max dt / 2`` [m/s] (0 for a UAV).

    Over a step with ``(v, b omega)`` held, P's velocity ``w`` turns at omega, so P ends at
    most ``|w| |omega| dt^2 / 2 <= mu dt`` from ``p + w dt``, with ``w_max =
    sqrt(v_max^2 + (b omega_max)^2)`` the largest speed of P. A row tightened by
    ``mu ||a||`` holds at the end of the step where the untightened one held for the
    straight line; it stays feasible while P can move away at mu, ``min(v_max,
    b omega_max) >= mu`` (:mod:`heatmon_env.scenario_safety` checks it).
    """
    lim = team.limits
    w_max = np.hypot(lim.v_max, team.b * lim.omega_max)
    return np.where(team.is_uav, 0.0, 0.5 * w_max * lim.omega_max * dt)
