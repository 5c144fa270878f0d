"""The policy interface shared by every controller of the comparison tool.

A :class:`Policy` decides for one agent: from that agent's observation and info
(the structured view of :class:`heatmon_env.parallel.HeatMonitoringEnv`) it returns the
agent's action in the env's action mode (``policy.action_mode``). Decentralised
controllers (the NMPC) hold one instance per agent; :class:`TeamPolicy` bundles them.
"""

from __future__ import annotations

import importlib.metadata
import inspect
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from heatmon_env.info import AgentInfo

if TYPE_CHECKING:  # pragma: no cover
    from heatmon_env.parallel import HeatMonitoringEnv

__all__ = ["ENTRY_POINTS", "POLICIES", "Policy", "SolverStats", "TeamPolicy", "available_policies",
           "make_policy", "policy_arguments", "policy_class", "register_policy"]


@dataclass
class SolverStats:
    """What one agent's policy reports about an episode (``Policy.stats()``).

    The one contract between a policy and the harness's reports and campaign store:
    per-solve lists have one entry per call that solved an optimisation problem.

    Attributes
    ----------
    steps : int
        ``act`` calls of the episode.
    solves : int
        Optimisation problems solved (0 for policies that solve none).
    failures : int
        Solves that failed and fell back (counted, never raised).
    solve_time : list of float
        Wall time of each solve [s] (the whole ``act`` call for the NMPC).
    solve_cpu_time : list of float
        CPU (thread) time of each solve [s].
    iterations : list of int
        Solver iterations of each solve.
    status : list of str
        Solver return status of each solve.
    extra : dict
        Policy-specific values (JSON-serialisable), e.g. the NMPC's ``cost_terms`` or the
        PTF's ``saturated_fraction``; never read by the harness as solve times.
    """

    steps: int = 0
    solves: int = 0
    failures: int = 0
    solve_time: list[float] = field(default_factory=list)
    solve_cpu_time: list[float] = field(default_factory=list)
    iterations: list[int] = field(default_factory=list)
    status: list[str] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """A plain (JSON-ready) dict of every field (the lists themselves, not copies)."""
        # shallow: a rollout serialises its stats at every checkpoint, and asdict's deep
        # copy of thousands of per-solve entries dominated that
        return {name: getattr(self, name) for name in self.__dataclass_fields__}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SolverStats:
        """The inverse of :meth:`as_dict` (unknown keys go to ``extra``)."""
        names = set(cls.__dataclass_fields__)
        known = {k: v for k, v in d.items() if k in names}
        extra = dict(known.pop("extra", {}) or {})
        extra.update({k: v for k, v in d.items() if k not in names})
        return cls(**known, extra=extra)


class Policy(ABC):
    """One agent's controller.

    A policy reaches the world through ``env.unwrapped`` (the scenario, the world),
    so it works behind PettingZoo wrappers.

    Attributes
    ----------
    action_mode : str
        ``"bezier"`` or ``"velocity"``: the env action mode this policy's actions are for.
    spec_argument : str or None
        The constructor argument that the ``ARG`` of a spec ``NAME:ARG`` fills
        (:func:`make_policy`); None when the policy takes none.
    trust_arguments : tuple of str
        Constructor arguments that lift a safeguard (``trust``: run a model folder's
        pickles, pass solver options unchecked). They come from the command line or a
        Python call only: a campaign design that sets one is refused.
    """

    action_mode: str = "bezier"
    spec_argument: str | None = None
    trust_arguments: tuple[str, ...] = ()

    def reset(self, env: HeatMonitoringEnv, agent: str, seed: int | None = None) -> None:
        """Prepare for a new episode of ``env`` as ``agent`` (called after ``env.reset``)."""
        self.env = env
        self.agent = agent

    @abstractmethod
    def act(self, observation: np.ndarray, info: AgentInfo) -> np.ndarray:
        """The agent's action for this control period."""

    def stats(self) -> SolverStats:
        """Per-episode statistics (solve times, failures...); none solved by default."""
        return SolverStats()


class TeamPolicy:
    """One policy instance per agent, made by ``factory(agent_name)``."""

    def __init__(self, factory: Callable[[str], Policy], agents: list[str]) -> None:
        self.policies = {a: factory(a) for a in agents}
        modes = {p.action_mode for p in self.policies.values()}
        if len(modes) != 1:
            raise ValueError(f"policies of one team must share an action_mode, got {modes}")
        self.action_mode = modes.pop()
        self.charging = None  # batteries: the hand-over rule (agents.charging), set by reset

    def reset(self, env: HeatMonitoringEnv, seed: int | None = None) -> None:
        """Reset every agent's policy; agent ``j`` of the env gets ``seed + j``."""
        from .charging import charging_rule

        agents = list(env.unwrapped.possible_agents)
        for a, p in self.policies.items():
            p.reset(env, a, seed=None if seed is None else seed + agents.index(a))
        self.charging = charging_rule(env)

    def act(self, observations: dict, infos: dict) -> dict[str, np.ndarray]:
        """Each agent's action: its policy's, or the charging rule's while it is home-bound."""
        rule = self.charging
        out = {}
        for a, obs in observations.items():
            act = rule.action(a, infos[a]) if rule is not None else None
            out[a] = self.policies[a].act(obs, infos[a]) if act is None else act
        return out

    def stats(self) -> dict[str, SolverStats]:
        return {a: p.stats() for a, p in self.policies.items()}


#: The policy registry: name -> policy class. Filled by :func:`register_policy` and, on
#: the first request of a name not yet in it, by the entry points of :data:`ENTRY_POINTS`.
POLICIES: dict[str, type[Policy]] = {}
#: Entry-point group through which installed packages add policies (named after the
#: distribution, as pyproject.toml declares it).
ENTRY_POINTS = "heatmon.policies"


def register_policy(name: str) -> Callable[[type[Policy]], type[Policy]]:
    """Class decorator adding a policy to the registry under ``name``.

    ``make_policy(name, agents)`` and the command line then reach it. A name taken by a
    different class raises ``ValueError`` (re-registering the same class, e.g. on a
    module reload, is allowed).
    """

    def deco(cls: type[Policy]) -> type[Policy]:
        old = POLICIES.get(name)
        if old is not None and _qualname(old) != _qualname(cls):
            raise ValueError(f"policy {name!r} is already registered by {_qualname(old)}")
        POLICIES[name] = cls
        return cls

    return deco


def _qualname(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


def _entry_points() -> dict[str, importlib.metadata.EntryPoint]:
    """The installed entry points of the policy group, by name."""
    return {ep.name: ep for ep in importlib.metadata.entry_points(group=ENTRY_POINTS)}


def available_policies() -> list[str]:
    """Names :func:`make_policy` accepts: the registered ones and the installed entry points."""
    return sorted(set(POLICIES) | set(_entry_points()))


def policy_class(name: str) -> type[Policy]:
    """The policy class registered as ``name``, loading its entry point if need be.

    Raises
    ------
    ValueError
        If no policy of that name is registered or installed (the message lists the
        available ones).
    """
    if name not in POLICIES:
        ep = _entry_points().get(name)
        if ep is None:
            raise ValueError(f"policy: must be one of {available_policies()} (learned as"
                             f" learned:PATH), got {name!r}")
        cls = ep.load()  # importing the module may register it already
        if not (isinstance(cls, type) and issubclass(cls, Policy)):
            raise ValueError(f"policy: entry point {name} = {ep.value} is not a Policy class")
        POLICIES.setdefault(name, cls)
    return POLICIES[name]


def make_policy(spec: str, agents: list[str], **kwargs: Any) -> TeamPolicy:
    """A team policy (one instance per agent) from a spec ``NAME`` or ``NAME:ARG``.

    ``NAME`` is any of :func:`available_policies` (``nmpc``, ``ptf``, ``hover``,
    ``random``, ``learned`` and whatever installed packages add). ``ARG`` goes to the
    constructor argument the class names in ``spec_argument`` (``learned:PATH`` gives
    ``path=PATH``). Extra keyword arguments go to each agent's policy constructor.
    """
    cls, kwargs = policy_arguments(spec, kwargs)
    make_team = getattr(cls, "make_team", None)  # a centralised policy decides for the team
    if make_team is not None:
        return make_team(agents, **kwargs)
    return TeamPolicy(lambda agent: cls(**kwargs), agents)


def policy_arguments(spec: str, kwargs: dict[str, Any] | None = None
                     ) -> tuple[type[Policy], dict[str, Any]]:
    """The class of a spec and its constructor arguments, checked before any is built.

    Raises
    ------
    ValueError
        An unknown policy, an argument after ``:`` for a policy that takes none (or none
        for one that needs it), or a keyword the constructor does not take (the message
        lists those it takes).
    """
    name, colon, arg = spec.partition(":")
    cls = policy_class(name)
    kwargs = dict(kwargs or {})
    key = cls.spec_argument
    if key is None and colon:
        raise ValueError(f"policy: {name} takes no argument after ':', got {spec!r}")
    if key is not None:
        if not arg:
            raise ValueError(f"policy: {name} needs a {key}, as {name}:{key.upper()}")
        kwargs = {key: arg, **kwargs}
    params = list(inspect.signature(cls.__init__).parameters.values())[1:]
    if not any(p.kind is p.VAR_KEYWORD for p in params):  # else the class checks its own
        names = [p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
        unknown = sorted(set(kwargs) - set(names))
        if unknown:
            raise ValueError(f"{cls.__name__}: {unknown[0]}: unknown option; allowed:"
                             f" {', '.join(names) or 'none'}")
    return cls, kwargs
