"""The extension interface: hooks with no-op defaults, in the style of MPE's ``BaseScenario``.

An extension is one class, built once per env from the env (its world and scenario), and
asked by the env at fixed points of an episode:

==================  =========================================================================
hook                when, and what it may change
==================  =========================================================================
``section``         the scenario section it reads (its ``schema.py``); ``active`` says
                    whether the scenario switches it on
``observation``     at build: append named blocks (or fields of the POI / other-robot
                    items) to the :class:`heatmon_env.observation.ObservationLayout`
``reset``           after the world's reset, with the env's seed
``check_actions``   before a step, with the actions as given
``physics_step``    the world's physics-step hook (batteries: drain, charge; the world owns it)
``barrier_rows``    rows the safety layer adds (the energy row; the safety layer owns them)
``after_period``    after the world's period, before anything is observed
``tell``            what each agent is told: may change the :class:`~heatmon_env.observation.View`
``observe``         fill its own blocks of every agent's observation
``infos``           add or change entries of ``infos[agent]``
``terminated``      set ``terminations[agent]`` and shrink ``env.agents``
==================  =========================================================================

The hooks run in the registry's order (:data:`heatmon_env.ext.registry.EXTENSIONS`), so an
extension sees what the ones before it did (noise is added to the messages a network
delivered). ``physics_step`` and ``barrier_rows`` are declared for completeness: the world's
period calls the batteries itself (:mod:`heatmon_env.world`) and the energy row is one of
the safety layer's rows (:mod:`heatmon_env.safety.energy_row`).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

__all__ = ["Extension"]


class Extension:
    """One extension of one env (module docstring). Every hook does nothing by default.

    Parameters
    ----------
    env : HeatMonitoringEnv
        The env being built: ``env.scenario``, ``env.world`` and the agents are set; the
        observation layout is not yet.
    """

    #: the scenario section it reads
    section: ClassVar[str] = ""

    def __init__(self, env: Any) -> None:
        self.env = env

    @classmethod
    def active(cls, scenario: Any) -> bool:
        """Whether ``scenario`` switches the extension on (its section is present)."""
        return getattr(scenario, cls.section, None) is not None

    # ------------------------------------------------------------------ build
    def observation(self, layout: Any) -> None:
        """Append this extension's blocks or item fields to ``layout``."""

    # ------------------------------------------------------------------ episode
    def reset(self, seed: int | None) -> None:
        """A new episode; ``seed`` is the env's ``reset(seed=...)``."""

    def check_actions(self, actions: Any) -> None:
        """The actions of a step as given, before the env reads them."""

    def physics_step(self, k: int, u: NDArray[np.float64], mid: NDArray[np.float64]) -> None:
        """After physics step ``k`` of a period with inputs ``u``, midpoints ``mid``."""

    def barrier_rows(self, safety: Any) -> None:
        """Attach rows to the safety layer at build."""

    def after_period(self) -> None:
        """After the world's period."""

    # ------------------------------------------------------------------ views
    def tell(self, view: Any) -> None:
        """Change what each agent is told (``view``, in place)."""

    def observe(self, obs: NDArray[np.float64], view: Any) -> None:
        """Fill this extension's entries of every agent's observation ``obs`` (N, size), in
        place; ``self.env.observation_layout.columns(block, field)`` names them."""

    def infos(self, infos: dict[str, dict], view: Any) -> None:
        """Add or change entries of ``infos[agent]``."""

    def terminated(self, terms: dict[str, bool]) -> None:
        """Terminate agents (``terms``) and drop them from ``env.agents``."""
