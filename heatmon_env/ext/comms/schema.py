"""The ``communication:`` section of a scenario: the heat map's source and the network.

The paper's agents read the heats from a ground control station (GCS) and receive every
other agent's control points one control period after they were issued, all of them,
always. This section keeps that as the default and adds (``docs/model.md``, "Without a
ground station"):

* ``heat_map``: ``ground_station`` (default, the paper's: every agent reads the true map)
  or ``consensus`` (each agent integrates its own estimate of the map from what it knows
  and runs a dynamic consensus on the heat values with its neighbours);
* the communication graph: ``complete`` (default), ``range`` (a link is up while the two
  robots are within ``radius`` [m], so the graph changes as they move) or ``fixed`` (the
  undirected ``edges`` given here, pairs of agent names or indices; ``[]`` disconnects
  everyone);
* the network: ``delay`` (control periods a message takes on a link, a scalar for every
  link or an N x N matrix, sender row, receiver column), ``drop_probability`` (each
  message on each link is lost independently with it, drawn from a generator seeded by
  the env's ``reset(seed=...)``) and ``broadcast_period`` (control periods between two
  messages of a robot);
* the estimator: ``consensus_gain`` kappa [1/s], ``others_model`` (``curve``: another
  robot is placed on the last curve received from it, at that curve's age; ``position``:
  at the last position it reported), ``max_age`` [s] (older news of a robot is ignored
  by the estimator; default the horizon T_f) and ``deployment_known`` (default true: before
  any message an agent places each other robot at its start, the hold curve issued at
  t = 0; false: a robot is unknown until a message of it arrives).

Ranges (one-line errors naming the field): ``radius > 0`` (required with ``range``),
``delay`` integers >= 0, ``0 <= drop_probability <= 1``, ``broadcast_period`` an integer
>= 1, ``consensus_gain >= 0``, ``max_age > 0``; with the scenario, every ``edges`` entry
names two distinct agents (a name or an index, never a boolean) and is given with
``graph: fixed`` only, a ``delay`` matrix is N x N, and the gain is refused unless, for
the largest delay d, ``kappa control_dt N < 2 sin(pi / (2 (2 d + 1)))`` (the Laplacian's
largest eigenvalue is at most N; the bound is that of ``e(k+1) = e(k) - eps lambda
e(k-d)``: exact for a fixed undirected graph with one delay on every link and no drops, a
guard otherwise, ``docs/model.md``).
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BeforeValidator, Field, ValidationInfo, field_validator

from ...scenario_parts import NonNegative, Positive, _Strict, finite_number

__all__ = ["Communication", "CommunicationField", "consensus_gain_bound"]

Probability = Annotated[float, finite_number(ge=0.0)]


def _agent_id(v: Any) -> str | int:
    if isinstance(v, bool) or not isinstance(v, (str, int)):  # YAML's true is no agent 1
        raise ValueError(f"must be an agent name or index (got {v!r})")
    return v


#: An agent of ``edges``: its name or its index (a boolean is neither).
AgentId = Annotated[str | int, BeforeValidator(_agent_id)]


class Communication(_Strict):
    """How heats and control points travel between the agents (module docstring)."""

    heat_map: Literal["ground_station", "consensus"] = "ground_station"
    graph: Literal["complete", "range", "fixed"] = "complete"
    radius: Positive | None = Field(default=None, validate_default=True,
                                    description="range graph: link range [m]")
    edges: list[list[AgentId]] = Field(default_factory=list,
                                       description="fixed graph: undirected agent pairs")
    delay: int | list[list[int]] = Field(default=0, description="control periods per link")
    drop_probability: Probability = 0.0
    broadcast_period: int = Field(default=1, ge=1, description="control periods")
    consensus_gain: NonNegative = Field(default=2.0, description="kappa [1/s]")
    others_model: Literal["curve", "position"] = "curve"
    max_age: Positive | None = Field(default=None, description="[s]; default horizon T_f")
    deployment_known: bool = Field(default=True, description="the others' starts as news")

    @field_validator("radius")
    @classmethod
    def _radius(cls, v: float | None, info: ValidationInfo) -> float | None:
        if info.data.get("graph") == "range" and v is None:
            raise ValueError("required with graph: range (the link range in metres)")
        return v

    @field_validator("edges")
    @classmethod
    def _edges(cls, v: list[list[str | int]]) -> list[list[str | int]]:
        for e, pair in enumerate(v):
            if len(pair) != 2:
                raise ValueError(f"entry {e} must be a pair [a, b] of agents, got {pair}")
        return v

    @field_validator("delay")
    @classmethod
    def _delay(cls, v: int | list[list[int]]) -> int | list[list[int]]:
        rows = v if isinstance(v, list) else [[v]]
        if any(d < 0 for row in rows for d in row):
            raise ValueError(f"must be integers >= 0 (control periods), got {v}")
        return v

    @field_validator("drop_probability")
    @classmethod
    def _probability(cls, v: float) -> float:
        if v > 1.0:
            raise ValueError(f"must be <= 1 (got {v})")
        return v

    @property
    def max_delay(self) -> int:
        """The largest link delay [control periods]."""
        return max(max(r) for r in self.delay) if isinstance(self.delay, list) else self.delay

    @property
    def ideal(self) -> bool:
        """The paper's network: complete graph, no delay, no drop, a message every period."""
        return (self.graph == "complete" and self.max_delay == 0
                and self.drop_probability == 0.0 and self.broadcast_period == 1)


def consensus_gain_bound(n: int, control_dt: float, delay: int) -> float:
    """The largest stable consensus gain kappa [1/s] for N agents and a delay of d periods.

    ``e(k+1) = e(k) - eps lambda e(k-d)`` is stable iff ``eps lambda < 2 sin(pi / (2 (2 d +
    1)))``; with ``eps = kappa control_dt`` and every Laplacian eigenvalue ``lambda <= N``.
    """
    return 2.0 * math.sin(math.pi / (2 * (2 * delay + 1))) / (max(n, 1) * control_dt)


def _check_with_scenario(c: Communication, info: ValidationInfo) -> Communication:
    """The checks that need the robots and the control period (skipped if those failed)."""
    robots: list[Any] | None = info.data.get("robots")
    dt = info.data.get("control_dt")
    if robots is None or dt is None:
        return c
    n = len(robots)
    # the default names, as Scenario assigns them after its fields are validated
    names = [r.name if r.name is not None else f"{r.kind}_{j}" for j, r in enumerate(robots)]
    for e, pair in enumerate(c.edges):
        idx = []
        for a in pair:
            if isinstance(a, int) and not 0 <= a < n:
                raise ValueError(f"edges.{e} names agent index {a}, out of range 0..{n - 1}")
            if isinstance(a, str) and a not in names:
                raise ValueError(f"edges.{e} names no agent {a!r} (agents: {', '.join(names)})")
            idx.append(a if isinstance(a, int) else names.index(a))
        if idx[0] == idx[1]:
            raise ValueError(f"edges.{e} must join two distinct agents, got {pair}")
    if c.edges and c.graph != "fixed":  # else silently ignored
        raise ValueError(f"edges: only with graph: fixed (graph {c.graph!r} has its own links;"
                         f" for these pairs alone, set graph: fixed)")
    if isinstance(c.delay, list) and (len(c.delay) != n or any(len(r) != n for r in c.delay)):
        raise ValueError(f"delay must be a scalar or a {n} x {n} matrix (sender row, receiver"
                         f" column), got {c.delay}")
    bound = consensus_gain_bound(n, dt, c.max_delay)
    if c.heat_map == "consensus" and c.consensus_gain >= bound:
        raise ValueError(
            f"consensus_gain must be < {bound:.4g} 1/s for {n} agents, control_dt {dt} and"
            f" delay {c.max_delay} (kappa dt N < 2 sin(pi / (2 (2 d + 1)))), got"
            f" {c.consensus_gain}")
    return c


#: The type of ``Scenario.communication``: the section with its cross-field checks.
CommunicationField = Annotated[Communication, AfterValidator(_check_with_scenario)]


#: the section of the scenario (:mod:`heatmon_env.ext.registry`); dumped only when not default
FIELD = (CommunicationField, Field(default_factory=Communication,
                                   exclude_if=lambda c: c == Communication()))


def check(scenario: Any) -> None:
    """Cross-field checks with the whole scenario: none beyond the field's own."""
