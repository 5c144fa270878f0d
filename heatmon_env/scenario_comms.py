"""Moved to :mod:`heatmon_env.ext.comms.schema` (the extension's folder); these names are re-exported
here for code that imports them from the old place."""

from .ext.comms.schema import (  # noqa: F401
    Probability,
    _agent_id,
    AgentId,
    Communication,
    consensus_gain_bound,
    _check_with_scenario,
    CommunicationField,
)
