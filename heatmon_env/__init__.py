"""heatmon: multi-robot persistent monitoring (Pagano et al.) as a PettingZoo environment."""

from .scenario import Scenario, ScenarioError, load_scenario

__all__ = ["Scenario", "ScenarioError", "load_scenario"]
__version__ = "0.1.0"

from .env import HeatMonitoringEnv, env, parallel_env  # noqa: E402

__all__ += ["HeatMonitoringEnv", "env", "parallel_env"]
