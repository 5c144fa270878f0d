"""Moved to :mod:`heatmon_env.ext.comms.schema` (the extension's folder); these names are
re-exported here for code that imports them from the old place."""

from .ext.comms.schema import (  # noqa: F401
    AgentId,
    Communication,
    CommunicationField,
    Probability,
    consensus_gain_bound,
    _agent_id,
    _check_with_scenario,
)
