"""Checking the actions given to :meth:`heatmon_env.parallel.HeatMonitoringEnv.step`.

An action is valid when it is an array of real numbers (ints or floats, not booleans or
strings), of one of the shapes of its action mode (:func:`action_shapes`), every entry
finite. Finite entries outside the action space are not errors: the env clips them.
An invalid action is refused (``invalid_action="raise"``, the default) with a message
from :func:`expected_action`, or replaced by the robot's hold action
(``invalid_action="hold"``, :func:`heatmon_env.bezier.hold`) and counted.
"""

from __future__ import annotations

import reprlib
from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from . import bezier

__all__ = ["INVALID_ACTION_MODES", "action_shapes", "actions_one_by_one", "bezier_actions",
           "check_action", "checked_action", "expected_action"]

F = NDArray[np.float64]

#: What ``step`` does with an invalid action: refuse it, or hold the robot and count it.
INVALID_ACTION_MODES = ("raise", "hold")


def action_shapes(action_mode: str) -> tuple[tuple[int, ...], ...]:
    """Accepted shapes: ``(12,)`` or the control points ``(4, 3)`` for Bezier actions,
    ``(3,)`` for velocities; the first is the action space's."""
    return ((12,), (4, 3)) if action_mode == "bezier" else ((3,),)


def check_action(action: Any, shapes: tuple[tuple[int, ...], ...]
                 ) -> tuple[NDArray[np.float64] | None, str | None]:
    """The action as a float array of shape ``shapes[0]``, or None and what is wrong.

    Returns
    -------
    array, None
        When valid (not yet clipped).
    None, str
        When not: the problem, e.g. ``"got nan at index 3"``, ``"got shape (11,)"``.
    """
    try:
        arr = np.asarray(action)
    except (ValueError, TypeError):  # ragged nesting
        return None, f"got {reprlib.repr(action)}, not an array of numbers"
    if arr.dtype.kind not in "iuf":
        what = (f"a {arr.dtype} array" if isinstance(action, np.ndarray)
                else f"{reprlib.repr(action)} ({type(action).__name__})")
        return None, f"got {what}, not numbers"
    if arr.shape not in shapes:
        return None, f"got shape {arr.shape}"
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        return None, f"got {arr.flat[bad[0]]} at index {int(bad[0])}"
    return arr.astype(float).reshape(shapes[0]), None


def _vec(x: NDArray[np.floating]) -> str:
    return "[" + ", ".join(f"{float(v):g}" for v in x) + "]"


def expected_action(space: spaces.Box, action_mode: str) -> str:
    """What a valid action of ``space`` is, in words: the shapes and the bounds."""
    if action_mode == "bezier":
        return (f"a finite array of shape (12,) or (4, 3): 4 control points (x, y, z), each"
                f" within {_vec(space.low[:3])} .. {_vec(space.high[:3])}")
    return (f"a finite array of shape (3,): (v_x, v_y, v_z) within {_vec(space.low)} .."
            f" {_vec(space.high)}")


# ---------------------------------------------------------------------- the env's actions
def bezier_actions(env: Any, actions: Mapping[str, Any], cp: F) -> bool:
    """All agents' valid Bezier actions of ``env`` (a
    :class:`heatmon_env.parallel.HeatMonitoringEnv`) written into ``cp`` at once; False
    when the one-by-one path (which also checks each action) is needed."""
    if env.action_mode != "bezier" or len(actions) != env.n_agents:
        return False
    values = list(actions.values())
    if not all(type(v) is np.ndarray and v.dtype.kind in "iuf" for v in values):
        return False  # lists, and arrays that np.asarray would upcast (bool to float)
    try:
        js = [env._index[ag] for ag in actions]
        a = np.asarray(values)
    except (KeyError, ValueError):
        return False
    if (a.shape[0] != env.n_agents
            or a.shape[1:] not in action_shapes("bezier") or not np.isfinite(a).all()):
        return False
    lo, hi = env._bezier_bounds
    cp[js] = np.minimum(np.maximum(a.reshape(env.n_agents, 12), lo), hi).reshape(-1, 4, 3)
    return True

def actions_one_by_one(env: Any, actions: Mapping[str, Any], cp: F) -> None:
    """Each agent's action of ``env`` checked (:func:`checked_action`) into ``cp``."""
    w = env.world
    for ag in actions:  # before anything is counted
        if ag not in env._index:
            raise ValueError(f"actions: no agent named {ag!r}; the agents are"
                             f" {', '.join(env.possible_agents)}")
    for ag, act in actions.items():
        j = env._index[ag]
        a = checked_action(env, ag, act)
        if a is None:  # invalid, and invalid_action="hold"
            env._invalid_actions[j] += 1
            cp[j] = bezier.hold(w.team.p[j])
        elif env.action_mode == "bezier":
            cp[j] = a.reshape(4, 3)
        else:
            cp[j] = bezier.constant_velocity(w.team.p[j], a, w.horizon)

def checked_action(env: Any, agent: str, action: Any) -> F | None:
    """The agent's action clipped to its space; None for an invalid one to hold, or a
    ``ValueError`` naming the agent, the problem, the shape and the bounds."""
    space = env.action_spaces[agent]
    a, problem = check_action(action, action_shapes(env.action_mode))
    if a is not None:
        return np.clip(a, space.low, space.high)
    if env.invalid_action == "hold":
        return None
    raise ValueError(
        f"actions[{agent!r}]: {problem}; expected {expected_action(space, env.action_mode)}"
        " (finite values outside are clipped; invalid_action='hold' holds the robot)")
