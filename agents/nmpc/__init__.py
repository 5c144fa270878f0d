"""Decentralised Bezier NMPC of the paper (Sec. III-E, III-F, IV), one instance per agent.

Each agent solves, every control period, the NLP (7)-(21) over the control points of its
own reference curve. The parts, in the order a problem is made:

* :mod:`~agents.nmpc.structure` -- :class:`ProblemStructure`, what fixes the NLP's
  symbols, from the scenario, the robot and its ``nmpc`` settings;
* :mod:`~agents.nmpc.config` -- :class:`NMPCConfig`, the settings, and an agent's from
  its scenario's ``nmpc:`` section (passed through by the world unread);
* :mod:`~agents.nmpc.formulation` -- decision variables, parameter layout, the cost
  terms and constraints, one function per equation;
* :mod:`~agents.nmpc.solvers` -- solver options, ``sqpmethod``/``ipopt`` construction,
  the JIT compile, and the process-wide cache of built problems;
* :mod:`~agents.nmpc.warm_start` -- the initial-guess candidates and their scoring;
* :mod:`~agents.nmpc.policy` -- :class:`NMPCPolicy`: the problem built once, each call
  only updates parameters and warm starts;
* :mod:`~agents.nmpc.act_c`, :mod:`~agents.nmpc.score` -- compiled, the whole act (and the
  warm start's scoring) as one C call, equal to the numpy path bit for bit.

See ``docs/nmpc.md`` for the formulation as implemented.
"""

from .config import NMPCConfig, scenario_settings
from .formulation import COST_TERMS, SLACK_L1, SLACK_L2, Formulation, formulate
from .policy import NMPCPolicy
from .solvers import Problem, build_problem, clear_cache, jit_cache_dir, solver_options
from .structure import (
    DEFAULT_HESSIAN,
    ProblemStructure,
    nmpc_config,
    options_key,
    problem_structure,
)
from .warm_start import MULTISTART_PERIOD, N_CANDIDATES, WarmStart

__all__ = [
    "COST_TERMS",
    "DEFAULT_HESSIAN",
    "MULTISTART_PERIOD",
    "N_CANDIDATES",
    "SLACK_L1",
    "SLACK_L2",
    "Formulation",
    "NMPCPolicy",
    "Problem",
    "ProblemStructure",
    "WarmStart",
    "build_problem",
    "clear_cache",
    "formulate",
    "jit_cache_dir",
    "NMPCConfig",
    "nmpc_config",
    "scenario_settings",
    "options_key",
    "problem_structure",
    "solver_options",
]
