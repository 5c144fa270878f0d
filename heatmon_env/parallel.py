"""PettingZoo parallel environment of multi-robot persistent monitoring."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from pettingzoo import ParallelEnv

from . import bezier
from .actions import INVALID_ACTION_MODES, actions_one_by_one, bezier_actions
from .env_options import DEFAULT_CONFIG, check_info_mode, merge_overrides, with_max_cycles
from .heat import heat_bounds, sigma
from .info import AgentInfo, SafetyInfo, safety_info
from .info_arrays import ArrayInfos
from .info_lazy import StepInfos
from .ext.registry import extension_classes
from .observation import View, clip_to_box, observation_index, velocity_bound, world_layout
from .render import RENDER_MODES, RenderState
from .scenario import Scenario, load_scenario
from .world import World

__all__ = ["Config", "HeatMonitoringEnv"]

F = NDArray[np.float64]
Config = str | Path | Mapping[str, Any] | Scenario


class HeatMonitoringEnv(ParallelEnv):
    """Persistent monitoring of POIs whose heat grows while unattended (Pagano et al.).

    ## Model
    The world (:class:`heatmon_env.world.World`) holds M POIs with heats ``xi``
    following (4)-(6), (36), N robots (UAV double integrator (26)-(27), UGV unicycle
    (29)-(30)) and the CBF-QP safety filter (22)-(25), (32)-(34). One ``step`` is one
    control period ``control_dt``: each agent issues a reference cubic Bezier over the
    horizon ``T_f``; the world samples it every ``physics_dt``, runs the tracker, the
    safety QP and the plant, and integrates the heats with RK4 from the true positions.
    With ``events:`` POIs appear, move and disappear during the episode
    (:mod:`heatmon_env.events`; ``docs/extensions.md``).

    ## Action space
    ``action_mode="bezier"`` (default): ``Box(12,)``, the four world-frame control points
    ``[c0, c1, c2, c3]`` flattened (x, y, z each; a UGV ignores z), bounded by the area
    (8); actions outside are clipped. ``action_mode="velocity"``: ``Box(3,)``, a velocity
    command ``(v_x, v_y, v_z)`` within the robot's limits, turned into the straight
    curve ``c_k = p + (k / 3) T_f v``, k = 0..3, from the current position ``p``.
    A Bezier action may also be given as its control points ``(4, 3)``. An action with
    NaN or inf, of another shape, or not of numbers is invalid (:mod:`heatmon_env.actions`):
    ``step`` refuses it with a ``ValueError`` naming the agent, the shape and the bounds,
    or, with ``invalid_action="hold"``, replaces it by the robot's hold action (its
    current position, :func:`heatmon_env.bezier.hold`) and counts it in
    ``infos[agent]["invalid_actions"]`` (this episode's invalid actions of the agent, in
    the infos of every ``step``). An action for an unknown agent is always refused; one for
    an agent that has left the team (batteries) is dropped and counted
    (:mod:`heatmon_env.ext.energy.extension`).

    ## Observation space
    ``Box(9 + 3 M + 15 (N - 1),)`` float32, every entry bounded, in named blocks
    (``env.observation_layout``, :class:`heatmon_env.observation.ObservationLayout`:
    ``layout.columns("pois", "xi")``). For agent j, in order:

    * ``own``: ``p`` (3), ``v`` (3, bounded by :func:`.velocity_bound`), ``cos theta``,
      ``sin theta``, ``t / T`` (9);
    * ``pois``, per POI i: ``mu_i - Pi p`` (2), ``xi_i`` (1) (its estimate under consensus);
    * ``others``, per other agent r (scenario order): ``p_r - p`` (3) and its last received
      control points relative to ``p`` (12) (``communication:``, :mod:`heatmon_env.ext.comms`);
      then the extensions' blocks (batteries: ``energy``, N entries).

    With ``events:`` (POIs added, moved, removed, :mod:`heatmon_env.ext.events`) the POI block
    covers ``M_max`` slots (``events.max_pois``), each with a presence bit after its three
    entries: ``Box(9 + 4 M_max + 15 (N - 1),)``; an empty slot is four zeros, the bounds are
    the whole episode's, a moving POI's ``mu_i`` is its place at the observation's time.

    An entry outside the Box (a robot out of the area) is clipped to it and counted in
    ``infos[agent]["observation_clips"]`` (this episode's observations with a clipped entry).

    The same information is given in ``infos[agent]``, no decoding needed: by default
    (``info_mode="arrays"``) an :class:`heatmon_env.info_arrays.AgentArrayInfo` of arrays
    with fixed keys and shapes (``others_<field>``: a row per other agent, ``safety_<field>``),
    as TorchRL's ``PettingZooWrapper`` needs; with ``info_mode="structured"`` an
    :class:`heatmon_env.info.AgentInfo` (``others``: name -> ``{position, control_points,
    issued_at, age, position_age}``, ``safety``), always in ``structured_infos`` too;
    ``poi_active`` is the POI mask (all 1 without events).
    ``state()`` gives the global state for centralised critics.

    ## Rewards
    Shared by all agents: ``-reward_scale * integral of xi^T H xi dt`` over the control
    period (trapezoidal at ``physics_dt``), i.e. the stage cost of (7) times ``Delta t``.
    ``infos[agent]["cost"]`` holds the unscaled integral; ``infos[agent]["safety"]``
    the barrier minima over the period, QP interventions and failures. With events a POI
    counts from the step it appears to the step it is removed (empty slots weigh 0).

    ## Episode end
    Termination only of a robot whose battery runs out (batteries). Truncation
    after ``duration / control_dt`` steps (``max_cycles``); agents are removed in the step
    they finish. POI events never end an episode. Once no agent is left, ``step({})``
    returns five empty dicts (as PettingZoo's own environments do, and SuperSuit's
    ``black_death_v3`` needs); any other action is refused until ``reset()``.

    ## Arguments
    config : str, Path, mapping or Scenario
        The scenario: a packaged config's name (``"single_uav"``, see
        :func:`heatmon_env.scenario.list_configs`), a YAML path, a mapping, or a scenario;
        ``"single_uav"`` when not given.
    render_mode : {None, "rgb_array", "human"}, keyword-only
        Matplotlib rendering (:mod:`heatmon_env.render`): "rgb_array" returns frames drawn
        on an Agg canvas, "human" opens a pyplot window; nothing is set up when None.
    action_mode : {"bezier", "velocity"}, keyword-only
    invalid_action : {"raise", "hold"}, keyword-only
        What ``step`` does with an invalid action (see "Action space"); default "raise".
    info_mode : {"arrays", "structured"}, keyword-only
        The form of ``infos[agent]`` (see "Observation space"); default "arrays".
    max_cycles : int, optional, keyword-only
        The episode length in control periods: ``duration = max_cycles * control_dt``
        (PettingZoo's name, as in its MPE environments); not together with ``duration``.
        The attribute ``max_cycles`` is the episode's length in either case.
    overrides : mapping, optional, keyword-only
        Scenario fields to replace, dotted for nested ones (``{"heat.k_d": 0.0}``).
    backend : {"auto", "compiled", "vm"}, keyword-only
        How the world evaluates its fused period (:class:`heatmon_env.world.World`):
        ``"auto"`` (default) turns to the period compiled to C after a hundred periods
        (cached; interpreted, with a ``RuntimeWarning``, when there is no C compiler),
        ``"compiled"`` compiles it before the first period, ``"vm"`` never does. The
        results are the same to the last bit.
    **field_overrides
        The same, as keywords (``duration=10``); a keyword that is neither an env option
        nor a scenario field is refused.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "name": "heatmon_v0", "render_modes": list(RENDER_MODES), "render_fps": 20,
        "is_parallelizable": True}

    def __init__(
        self,
        config: Config = DEFAULT_CONFIG,
        *,
        render_mode: str | None = None,
        action_mode: str = "bezier",
        invalid_action: str = "raise",
        info_mode: str = "arrays",
        max_cycles: int | None = None,
        overrides: Mapping[str, Any] | None = None,
        backend: str = "auto",
        **field_overrides: Any,
    ) -> None:
        fields = with_max_cycles(config, max_cycles, merge_overrides(overrides, field_overrides))
        self.scenario = load_scenario(config, **fields)
        self.max_cycles = self.scenario.n_steps
        self.info_mode = check_info_mode(info_mode)
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(
                f"render_mode: must be None, 'rgb_array' or 'human', got {render_mode!r}")
        if action_mode not in ("bezier", "velocity"):
            raise ValueError(f"action_mode: must be 'bezier' or 'velocity', got {action_mode!r}")
        self.render_mode = render_mode
        self.action_mode = action_mode
        if invalid_action not in INVALID_ACTION_MODES:
            raise ValueError(
                f"invalid_action: must be 'raise' or 'hold', got {invalid_action!r}")
        self.invalid_action = invalid_action
        self._invalid_actions = np.zeros(len(self.scenario.robots), int)  # this episode's
        self._obs_clips = np.zeros(len(self.scenario.robots), int)  # observations clipped
        self.world = World(self.scenario, backend=backend)
        sc = self.scenario
        self.possible_agents = list(sc.agent_names)
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        n, m = self.world.n, self.world.m
        # other agents of each agent, scenario order: (N, N - 1)
        self._others_idx = np.array([[r for r in range(n) if r != j] for j in range(n)],
                                    int).reshape(n, n - 1)
        self._events = sc.events is not None  # POIs come and go: a mask bit per slot
        # the extensions the scenario switches on, in the registry's order (heatmon_env.ext)
        self._extensions = [cls(self) for cls in extension_classes() if cls.active(sc)]
        self._comms = next(e for e in self._extensions if e.section == "communication")
        # the world's layout as one gather, for the batched env (no extension changes it)
        self._obs_plus, self._obs_minus = observation_index(n, m, self._events)
        self.n_agents, self.n_pois = n, m
        a = sc.area
        self._lo = np.zeros(3)
        self._hi = np.array([a.lx, a.ly, a.lz])
        p, hg = sc.pois, sc.heat
        xi0 = p.xi0 if p.positions is not None else p.random.xi0  # values, or their range
        xi0 = np.r_[xi0, [a.xi0 for a in sc.events.add]] if self._events else xi0
        xi_lo, xi_hi = heat_bounds(xi0, hg.k_r, hg.k_d, sc.duration)
        self.heat_bounds = (xi_lo, xi_hi)  # every heat of the episode lies within
        self.velocity_bound = vb = velocity_bound(sc)  # (3,) [m/s], every robot's
        #: the observation's named blocks: the world's, then the extensions'
        self.observation_layout = world_layout(n, m, a, vb, (xi_lo, xi_hi))
        for ext in self._extensions:
            ext.observation(self.observation_layout)
        self._obs_lo, self._obs_hi = self.observation_layout.bounds()
        self._poi_cols = self.observation_layout.columns("pois")  # (m, fields)
        self._gather_plus, self._gather_minus = observation_index(n, m)
        self._world_cols = self.observation_layout.world_columns()
        # PettingZoo's dict attributes, read by wrappers (skrl's) that do not call the methods
        self.observation_spaces: dict[str, spaces.Box] = {
            ag: spaces.Box(self._obs_lo, self._obs_hi, dtype=np.float32)
            for ag in self.possible_agents
        }
        team = self.world.team
        self.action_spaces: dict[str, spaces.Box] = {}
        for j, ag in enumerate(self.possible_agents):
            if action_mode == "bezier":
                lo = np.tile(self._lo, 4).astype(np.float32)
                hi = np.tile(self._hi, 4).astype(np.float32)
            else:
                hi = team.speed_box[j].astype(np.float32)
                lo = -hi
            self.action_spaces[ag] = spaces.Box(lo, hi, dtype=np.float32)
        b_lo = np.tile(self._lo, 4).astype(np.float32).astype(float)
        b_hi = np.tile(self._hi, 4).astype(np.float32).astype(float)
        self._bezier_bounds = (b_lo, b_hi)  # the Box bounds of every Bezier action
        st_lo = np.r_[np.tile(self._lo, n), np.tile(-vb, n), [-np.pi] * n, [xi_lo] * m,
                      [0.0] * (2 * m), 0.0, [0.0] * (m * self._events)]
        st_hi = np.r_[np.tile(self._hi, n), np.tile(vb, n), [np.pi] * n, [xi_hi] * m,
                      np.tile(self._hi[:2], m), 1.0, [1.0] * (m * self._events)]
        self.state_space = spaces.Box(st_lo.astype(np.float32), st_hi.astype(np.float32),
                                      dtype=np.float32)
        self._fig = None
        self._np_random: np.random.Generator | None = None
        self._last_step = None
        self._array_infos = ArrayInfos.of_world(self.possible_agents, self.world)
        self._infos: StepInfos | None = None  # of the last reset / step

    @property
    def structured_infos(self) -> dict[str, AgentInfo]:
        """The structured infos of the last ``reset`` / ``step`` (whatever ``info_mode``)."""
        return self._infos.structured() if self._infos is not None else {}

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[agent]

    # ------------------------------------------------------------------ API
    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, NDArray[np.float32]], dict[str, dict]]:
        if seed is not None or self._np_random is None:
            self._np_random, _ = gymnasium.utils.seeding.np_random(seed)
        self.world.reset(self._np_random)
        for ext in self._extensions:
            ext.reset(seed)
        self._obs_clips[:] = 0
        self.agents = list(self.possible_agents)
        self._last_step = None
        obs = self._observe(invalid=False)
        if self.render_mode == "human":
            self.render()
        return obs, self._infos.public(self.info_mode)

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            if isinstance(actions, Mapping) and not actions:
                return {}, {}, {}, {}, {}  # as PettingZoo's own envs: nothing left to step
            raise RuntimeError("step() called on a finished episode: call reset() first")
        if not isinstance(actions, Mapping):
            raise TypeError(
                f"actions: must be a mapping agent -> action, got {type(actions).__name__}")
        for ext in self._extensions:  # batteries: count those for absent robots
            ext.check_actions(actions)
        w = self.world
        if w.steps == 0:  # a new episode: count its invalid actions afresh
            self._invalid_actions = np.zeros(self.n_agents, int)
        cp = w.control_points.copy()
        if not self._bezier_actions(actions, cp):
            self._actions_one_by_one(actions, cp)
        # an agent that gives no action keeps its held reference (re-parameterised exactly)
        missing = [self._index[ag] for ag in self.agents if ag not in actions]
        for j in missing:
            cp[j] = bezier.resample(w.control_points[j], self.scenario.control_dt, w.horizon)
        res = w.step(cp)
        obs, rewards, terms, truncs = self._finish_step(res)
        return obs, rewards, terms, truncs, self._infos.public(self.info_mode)

    def _bezier_actions(self, actions: Mapping[str, Any], cp: F) -> bool:
        return bezier_actions(self, actions, cp)

    def _actions_one_by_one(self, actions: Mapping[str, Any], cp: F) -> None:
        actions_one_by_one(self, actions, cp)

    def _finish_step(self, res: Any) -> tuple[dict, dict, dict, dict]:
        w = self.world
        for ext in self._extensions:  # messages and estimates, POI estimates
            ext.after_period()
        self._last_step = res
        reward = -self.scenario.reward_scale * res.cost
        truncated = w.steps >= self.scenario.n_steps
        obs = self._observe(invalid=True)
        agents = self.agents
        rewards = {ag: float(reward) for ag in agents}
        terms = {ag: False for ag in agents}
        truncs = {ag: bool(truncated) for ag in agents}
        for ext in self._extensions:  # batteries: robots that ran out, terminated, then gone
            ext.terminated(terms)
        if truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terms, truncs

    # ------------------------------------------------------------------ views
    def _observe(self, invalid: bool) -> dict[str, NDArray[np.float32]]:
        """Every agent's observation; the step's infos (:attr:`_infos`, each made when
        first read, :mod:`heatmon_env.info_lazy`) from the same instant."""
        w = self.world
        tfrac = min(w.t / self.scenario.duration, 1.0)
        # what each agent is told (the truth, then each extension's say), as named blocks,
        # then clipped to the Box (and counted)
        view = View.of_world(w, tfrac, self._others_idx)
        for ext in self._extensions:
            ext.tell(view)
        obs64 = np.zeros((self.n_agents, self._obs_lo.size))
        obs64[:, self._world_cols] = view.world_blocks(self._gather_plus, self._gather_minus)
        for ext in self._extensions:
            ext.observe(obs64, view)
        all_obs = obs64.astype(np.float32)
        hidden = view.hidden_pois
        empty = self._poi_cols[hidden].ravel() if hidden is not None else None  # zeros
        self._obs_clips += clip_to_box(all_obs, self._obs_lo, self._obs_hi, empty)
        self._infos = StepInfos(self, view, invalid)
        return {ag: all_obs[self._index[ag]] for ag in self.agents}

    def _safety_info(self) -> SafetyInfo:
        return safety_info(self._last_step, self.world.safety.stats, self.n_agents,
                           self.scenario.safety_distance)

    def state(self) -> NDArray[np.float32]:
        """Global state: positions, velocities, headings, heats, POI centres, ``t / T``
        (and, with events, the POI mask)."""
        w = self.world
        s = np.concatenate([w.team.p.ravel(), w.team.v.ravel(),
                            np.angle(np.exp(1j * w.team.theta)),
                            np.clip(w.xi, *self.heat_bounds), w.poi_xy.ravel(),
                            [min(w.t / self.scenario.duration, 1.0)],
                            w.poi_active if self._events else []])
        return np.clip(s.astype(np.float32), self.state_space.low, self.state_space.high)

    # ------------------------------------------------------------------ render
    def render_state(self) -> RenderState:
        """What a frame shows now: robots, their curves, POIs, heats, zones, area."""
        w, sc = self.world, self.scenario
        ts = np.linspace(0.0, w.horizon, 20)
        curves = np.stack([bezier.position(c, ts, w.horizon)[:, :2] for c in w.control_points])
        return RenderState(
            t=w.t, area=(sc.area.lx, sc.area.ly), positions=w.team.p.copy(),
            is_uav=w.team.is_uav.copy(), curves=curves,
            poi_xy=w.poi_xy[w.poi_active], xi=w.xi[w.poi_active],  # the POIs that exist
            sigma=sigma(w.xi, w.gains[2], w.gains[3], w.gains[4])[w.poi_active],
            heat_range=(self.heat_bounds[0], max(float(np.max(w.xi0)), 1.0)),
            zones=np.array([[*z.center, z.radius] for z in sc.no_fly_zones],
                           float).reshape(-1, 3))

    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode is None:
            gymnasium.logger.warn("render() called with render_mode None: nothing to draw")
            return None
        from .render import draw_frame, make_figure

        if self._fig is None:
            self._fig = make_figure(self.render_mode)
        frame = draw_frame(self._fig, self.render_state())
        return frame if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        if self._fig is not None:
            from .render import close_figure

            close_figure(self._fig)
            self._fig = None

