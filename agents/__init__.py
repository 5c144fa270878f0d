"""Policies for the heatmon environment: NMPC, the PTF baseline, simple references, learned."""

from .base import Policy, TeamPolicy, make_policy

__all__ = ["Policy", "TeamPolicy", "make_policy"]
