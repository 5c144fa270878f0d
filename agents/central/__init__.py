"""Centralised NMPC: one problem for the whole team, the reference of :mod:`agents.nmpc`.

* :mod:`~agents.central.formulation` -- the team's NLP: every agent's free control points,
  the heats predicted from the joint curves, the agents' costs (7) summed;
* :mod:`~agents.central.policy` -- :class:`CentralNMPC`, a team policy built once per
  team structure, each call only updating parameters (``make_policy("central", ...)``).

``docs/decentralised.md`` ("The price of decentralisation") compares it with the
decentralised NMPC.
"""

from .formulation import TEAM_TERMS, TeamFormulation, formulate_team
from .policy import CentralNMPC, CentralNMPCPolicy, TeamProblem, build_team_problem

__all__ = ["TEAM_TERMS", "CentralNMPC", "CentralNMPCPolicy", "TeamFormulation", "TeamProblem",
           "build_team_problem", "formulate_team"]
