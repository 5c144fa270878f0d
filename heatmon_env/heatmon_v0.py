"""``heatmon_v0``: the versioned environment module, named in ``metadata["name"]``.

As PettingZoo's environments (``from mpe2 import simple_spread_v4``), the version is in
the module's name and the module gives the constructors::

    from heatmon_env import heatmon_v0

    env = heatmon_v0.parallel_env("single_uav", duration=30.0)  # ParallelEnv
    aec = heatmon_v0.env("single_uav")  # the same under the AEC API

A change of the environment's dynamics, spaces or rewards that makes results
incomparable gets a new module (``heatmon_v1``); this one keeps its behaviour.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pettingzoo.utils import parallel_to_aec

from .env_options import DEFAULT_CONFIG
from .parallel import Config, HeatMonitoringEnv

__all__ = ["HeatMonitoringEnv", "env", "parallel_env"]


def parallel_env(config: Config = DEFAULT_CONFIG, *, render_mode: str | None = None,
                 action_mode: str = "bezier", invalid_action: str = "raise",
                 info_mode: str = "arrays", max_cycles: int | None = None,
                 overrides: Mapping[str, Any] | None = None, backend: str = "auto",
                 **field_overrides: Any) -> HeatMonitoringEnv:
    """Make the parallel environment (see :class:`HeatMonitoringEnv` for the arguments)."""
    return HeatMonitoringEnv(config, render_mode=render_mode, action_mode=action_mode,
                             invalid_action=invalid_action, info_mode=info_mode,
                             max_cycles=max_cycles, overrides=overrides, backend=backend,
                             **field_overrides)


def env(config: Config = DEFAULT_CONFIG, *, render_mode: str | None = None,
        action_mode: str = "bezier", invalid_action: str = "raise", info_mode: str = "arrays",
        max_cycles: int | None = None, overrides: Mapping[str, Any] | None = None,
        backend: str = "auto", **field_overrides: Any):
    """The same environment under PettingZoo's AEC API, through its converter."""
    return parallel_to_aec(parallel_env(config, render_mode=render_mode, action_mode=action_mode,
                                        invalid_action=invalid_action, info_mode=info_mode,
                                        max_cycles=max_cycles, overrides=overrides,
                                        backend=backend, **field_overrides))
