"""Inputs refused instead of turned into NaN: the probes of a new user, as tests.

Every bad scenario field, config file and action is refused with a one-line message naming
the field (and its range where it has one), or -- actions with ``invalid_action="hold"``
-- replaced by the robot's hold action and counted; the probes accepted by design are
listed too.
"""

import math
from pathlib import Path

import numpy as np
import pytest

import heatmon_env
from heatmon_env import ScenarioError, load_scenario

NAN, INF = math.nan, math.inf
PACKAGED = Path(__file__).resolve().parent.parent / "heatmon_env" / "configs"

# ---------------------------------------------------------------- scenario fields
# (packaged config, overrides, the exact message)
NON_FINITE = [  # one probe per class of number field
    ("single_uav", {"area.lx": NAN},
     "area.lx: must be a finite number >= 0.001 and <= 100000 (got nan)"),
    ("single_uav", {"control_dt": NAN},
     "control_dt: must be a finite number > 0 and <= 1e+06 (got nan)"),
    ("single_uav", {"physics_dt": INF},
     "physics_dt: must be a finite number > 0 and <= 1e+06 (got inf)"),
    ("single_uav", {"horizon": INF}, "horizon: must be a finite number > 0 and <= 1e+06 (got inf)"),
    ("single_uav", {"duration": INF}, "duration: must be a finite number > 0 (got inf)"),
    ("single_uav", {"coverage_radius": NAN},
     "coverage_radius: must be a finite number > 0 and <= 100000 (got nan)"),
    ("single_uav", {"safety_distance": -INF},
     "safety_distance: must be a finite number > 0 and <= 100000 (got -inf)"),
    ("single_uav", {"reward_scale": INF}, "reward_scale: must be a finite number > 0 (got inf)"),
    ("single_uav", {"heat.k_d": NAN}, "heat.k_d: must be a finite number >= 0 (got nan)"),
    ("single_uav", {"heat.k_r": [1.0, NAN, 1.0, 1.0, 1.0]},
     "heat.k_r.1: must be a finite number >= 0 (got nan)"),
    ("single_uav", {"heat.k_sigma": -INF},
     "heat.k_sigma: must be a finite number >= 0 (got -inf)"),
    ("single_uav", {"heat.sigma_min": NAN},
     "heat.sigma_min: must be a finite number >= 0.001 and <= 100000 (got nan)"),
    ("single_uav", {"heat.sigma_max": INF},
     "heat.sigma_max: must be a finite number > 0 and <= 100000 (got inf)"),
    ("single_uav", {"heat.H": INF}, "heat.H: must be a finite number > 0 (got inf)"),
    ("single_uav", {"heat.l_max": NAN},
     "heat.l_max: must be a finite number >= 0.001 and <= 100000 (got nan)"),
    ("single_uav", {"pois.xi0": NAN}, "pois.xi0: must be a finite number (got nan)"),
    ("single_uav", {"pois.positions.0": [NAN, 1.0]},
     "pois.positions.0.0: must be a finite number (got nan)"),
    ("single_uav", {"robots.0.start": [1.0, INF, 1.0]},
     "robots.0.start.1: must be a finite number (got inf)"),
    ("single_uav", {"robots.0.a_max": NAN},
     "robots.0.a_max: must be a finite number > 0 and <= 10000 (got nan)"),
    ("single_uav", {"robots.0.K1": NAN},
     "robots.0.K1: must be a finite number > 0 and <= 1e+06 (got nan)"),
    ("single_uav", {"robots.0.K2": [10.0, INF, 10.0]},
     "robots.0.K2.1: must be a finite number > 0 and <= 1e+06 (got inf)"),
    ("single_uav", {"robots.0.safety.gamma1": NAN},
     "robots.0.safety.gamma1: must be a finite number > 0 (got nan)"),
    ("single_uav", {"robots.0.safety.boundary_margin": INF},
     "robots.0.safety.boundary_margin: must be a finite number >= 0 (got inf)"),
    ("single_uav", {"robots.0.safety.collision_sharing": NAN},
     "robots.0.safety.collision_sharing: must be a finite number >= 1 (got nan)"),
    ("single_uav_nofly", {"no_fly_zones.0.radius": INF},
     "no_fly_zones.0.radius: must be a finite number > 0 and <= 100000 (got inf)"),
    ("single_uav_nofly", {"no_fly_zones.0.center": [NAN, 4.0]},
     "no_fly_zones.0.center.0: must be a finite number >= -100000 and <= 100000 (got nan)"),
    ("campaign_scenario", {"pois.random.region": [[1.0, NAN], [1.0, 5.0]]},
     "pois.random.region.0.1: must be a finite number (got nan)"),
    ("campaign_scenario", {"pois.random.xi0": [0.0, INF]},
     "pois.random.xi0.1: must be a finite number (got inf)"),
    ("uav_ugv", {"robots.1.v_max": NAN},
     "robots.1.v_max: must be a finite number > 0 and <= 1000 (got nan)"),
    ("uav_ugv", {"robots.1.start": [2.1, 2.0, NAN]},
     "robots.1.start.2: must be a finite number (got nan)"),
]

OUT_OF_RANGE = [
    ("single_uav", {"heat.k_d": -1.0}, "heat.k_d: must be >= 0 (got -1.0)"),
    ("single_uav", {"heat.sigma_min": 0.0},
     "heat.sigma_min: must be >= 0.001 and <= 100000 (got 0.0)"),
    ("single_uav", {"heat.sigma_max": 0.1},
     "heat.sigma_max: must be > heat.sigma_min (got sigma_min=0.1, sigma_max=0.1)"),
    ("single_uav", {"heat.sigma_max": [0.5, 0.5, 0.05, 0.5, 0.5]},
     ("heat.sigma_max: must be > heat.sigma_min (got sigma_min=0.1, sigma_max=[0.5, 0.5, 0.05,"
     " 0.5, 0.5])")),
    ("single_uav", {"heat.H": 0.0}, "heat.H: must be > 0 (got 0.0)"),
    ("single_uav", {"area.ly": -1.0}, "area.ly: must be >= 0.001 and <= 100000 (got -1.0)"),
    ("single_uav", {"physics_dt": 0.03},
     "physics_dt: must divide control_dt exactly (got 0.03 and 0.05)"),
    ("single_uav", {"duration": 1e300}, "duration: must be <= 1e+06 s (got 1e+300)"),
    ("single_uav", {"heat.k_r": 1e300},
     "heat.k_r: heats could reach 1.35e+302 over duration 150 s, beyond the float32"
     " observations' range (keep 0.9 max(k_r) T + max(xi0) below 1.7e+38)"),
    ("single_uav", {"duration": 0.01},
     "duration: must be >= control_dt = 0.05, one control period (got 0.01)"),
    ("single_uav", {"horizon": 0.01},
     "horizon: must be >= control_dt = 0.05, one control period (got 0.01)"),
    ("single_uav", {"robots.0.v_xy_max": 0.0},
     "robots.0.v_xy_max: must be > 0 and <= 1000 (got 0.0)"),
    ("single_uav", {"robots.0.K1": -5.0}, "robots.0.K1: must be > 0 and <= 1e+06 (got -5.0)"),
    ("single_uav", {"robots.0.safety.gamma2": 0.0},
     "robots.0.safety.gamma2: must be > 0 (got 0.0)"),
    ("single_uav", {"robots.0.safety.collision_sharing": 0.5},
     "robots.0.safety.collision_sharing: must be >= 1 (got 0.5)"),
    ("single_uav", {"robots.0.safety.boundary_margin": 1.25},
     "robots.0.safety.boundary_margin: must be < half the area's smallest side 1.25 (got 1.25)"),
    ("single_uav", {"reward_scale": 0.0}, "reward_scale: must be > 0 (got 0.0)"),
    ("single_uav", {"robots.0.a_max": "fast"},
     "robots.0.a_max: must be a finite number > 0 and <= 10000 (got 'fast')"),
    ("single_uav", {"robots.0.a_max": True},
     "robots.0.a_max: must be a finite number > 0 and <= 10000 (got True)"),
    ("campaign_scenario", {"pois.random.count": 0}, "pois.random.count: must be >= 1 (got 0)"),
    ("single_uav", {"robots.0.kind": "boat"},
     "robots.0.kind: must be one of 'uav', 'ugv' (got 'boat')"),
    ("single_uav", {"area.lx": NAN, "duration": INF},
     ("invalid scenario: 2 errors: area.lx: must be a finite number >= 0.001 and <= 100000"
      " (got nan); duration: must be a finite number > 0 (got inf)")),
]

BAD_STARTS = [
    ("single_uav", {"robots.0.start": [3.0, 1.0, 1.0]},
     "robots.0.start: must lie in the area [0, 2.5] x [0, 4.5], got [3.0, 1.0, 1.0]"),
    ("single_uav", {"robots.0.start": [1.0, 1.0, 3.5]},
     "robots.0.start: z must lie in [0, 3.0], got 3.5"),
    ("single_uav", {"robots.0.start": [1.0, 1.0]},
     "robots.0.start: a UAV start is [x, y, z], got [1.0, 1.0]"),
    ("single_uav", {"no_fly_zones": [{"center": [1.25, 0.5], "radius": 0.3}]},
     "robots.0.start: lies inside no_fly_zones.0 (center [1.25, 0.5], radius 0.3)"),
    ("single_uav", {"robots.0.safety.boundary_margin": 0.5},
     ("robots.0.start: must lie at least safety.boundary_margin 0.5 inside the area (the"
     " boundary barrier is on), got [1.25, 0.3, 1.0]")),
    ("three_uav_kd1", {"robots.1.start": [1.25, 0.8, 1.0]},  # the same start as uav_0
     "robots.1.start: must be at least safety_distance 0.4 from robots.0 (uav_0), got 0 apart"),
    ("three_uav_kd1", {"robots.1.start": [1.25, 1.1, 1.0]},
     ("robots.1.start: must be at least safety_distance 0.4 from robots.0 (uav_0), got 0.3"
     " apart")),
    ("three_uav_kd1", {"robots.2.start": [1.25, 2.25, 1.2]},  # 3-D: 0.2 above uav_1
     ("robots.2.start: must be at least safety_distance 0.4 from robots.1 (uav_1), got 0.2"
     " apart")),
    ("three_uav_kd1", {"robots.1.name": "uav_0"}, "robots.1.name: must be unique, 'uav_0' repeats"),
]

BAD_POIS = [
    ("single_uav", {"pois.positions.1": [2.0, 5.0]},
     "pois.positions.1: must lie in the area [0, 2.5] x [0, 4.5], got [2.0, 5.0]"),
    ("single_uav", {"no_fly_zones": [{"center": [1.25, 2.25], "radius": 0.3}]},
     ("pois.positions.2: lies inside no_fly_zones.0 (center [1.25, 2.25], radius 0.3); set"
     " covers_pois: true to allow")),
    ("single_uav", {"pois.positions": []},
     "pois.positions: at least one POI is needed (M >= 1), got M = 0"),
    ("campaign_scenario", {"pois.random.region": [[1.0, 7.0], [1.0, 5.0]]},
     ("pois.random.region: must lie in the area [0, 6.0] x [0, 6.0], got [[1.0, 7.0], [1.0,"
     " 5.0]]")),
    ("campaign_scenario", {"pois.random.region": [[1.0, 5.0], [3.0, 3.0]]},
     ("pois.random.region: must be [[x_min, x_max], [y_min, y_max]] with min < max, got"
     " [[1.0, 5.0], [3.0, 3.0]]")),
    ("campaign_scenario", {"pois.random.xi0": [5.0, 1.0]},
     "pois.random.xi0: must be [low, high] with low <= high, got [5.0, 1.0]"),
]

BAD_LENGTHS = [
    ("single_uav", {"heat.k_d": [1.0, 1.0]},
     "heat.k_d: needs one value per POI (5) or a scalar, got 2"),
    ("single_uav", {"heat.H": [1.0] * 4}, "heat.H: needs one value per POI (5) or a scalar, got 4"),
    ("single_uav", {"pois.xi0": [1.0, 2.0, 3.0]},
     "pois.xi0: needs one value per POI (5) or a scalar, got 3"),
    ("single_uav", {"robots.0.K1": [50.0, 50.0]},
     ("robots.0.K1: must be a scalar or one value per axis [x, y, z] (length 1 or 3), got"
     " [50.0, 50.0]")),
    ("single_uav", {"robots.0.K2": []},
     "robots.0.K2: must be a scalar or one value per axis [x, y, z] (length 1 or 3), got []"),
    ("single_uav", {"pois.positions.1": [2.0, 1.0, 0.0]},
     "pois.positions: POI 1 must be [x, y], got [2.0, 1.0, 0.0]"),
    ("single_uav_nofly", {"no_fly_zones.0.center": [2.0, 4.0, 0.0]},
     "no_fly_zones.0.center: must be [x, y], got [2.0, 4.0, 0.0]"),
    ("campaign_scenario", {"pois.random.region": [[1.0, 5.0]]},
     ("pois.random.region: must be [[x_min, x_max], [y_min, y_max]] with min < max, got"
     " [[1.0, 5.0]]")),
]

REFUSED = NON_FINITE + OUT_OF_RANGE + BAD_STARTS + BAD_POIS + BAD_LENGTHS


def _id(probe) -> str:
    return probe[0] + ":" + ",".join(probe[1])


@pytest.mark.parametrize("config,overrides,message", REFUSED, ids=[_id(p) for p in REFUSED])
def test_bad_scenario_is_refused_in_one_line(config, overrides, message):
    with pytest.raises(ScenarioError) as err:
        load_scenario(config, **overrides)
    assert str(err.value) == message
    assert "\n" not in message


def test_nonfinite_values_through_the_env_and_a_yaml_file(tmp_path):
    """YAML's .nan and .inf reach the same messages; the env refuses before building."""
    text = (PACKAGED / "single_uav.yaml").read_text()
    path = tmp_path / "nan.yaml"
    path.write_text(text.replace("k_d: 1.0", "k_d: .nan").replace("horizon: 1.5", "horizon: .inf"))
    with pytest.raises(ScenarioError) as err:
        heatmon_env.parallel_env(path)
    assert str(err.value) == ("invalid scenario: 2 errors: horizon: must be a finite number > 0"
                              " and <= 1e+06 (got inf); heat.k_d: must be a finite number >= 0"
                              " (got nan)")
    with pytest.raises(ScenarioError, match=r"^duration: must be a finite number > 0 \(got inf\)$"):
        heatmon_env.parallel_env("single_uav", duration=INF)


# (config, overrides, a check of the loaded scenario)
ACCEPTED = [
    ("single_uav", {"pois.xi0": -2.0}, lambda s: s.pois.xi0 == -2.0),  # heats may be negative
    ("single_uav", {"heat.k_d": 0.0}, lambda s: s.heat.k_d == 0.0),  # V-C's static deployment
    ("single_uav", {"robots.0.K1": [50.0, 50.0, 20.0]}, lambda s: s.robots[0].K1[2] == 20.0),
    ("single_uav", {"physics_dt": "5e-3"}, lambda s: s.physics_dt == 0.005),  # YAML: a str
    ("three_uav_kd1", {"robots.1.start": [1.25, 1.2, 1.0]},  # exactly safety_distance apart
     lambda s: s.robots[1].start[1] == 1.2),
    ("three_uav_kd1", {"robots.0.safety.collision": False, "robots.1.safety.collision": False,
                       "robots.1.start": [1.25, 0.8, 1.0]},  # no collision barrier: no rule
     lambda s: s.robots[0].start == s.robots[1].start),
    ("uav_ugv", {"robots.1.start": [0.4, 2.0, 0.0]},  # the UGV 1 m below the UAV (3-D)
     lambda s: s.robots[1].start[:2] == s.robots[0].start[:2]),
    ("single_uav", {"no_fly_zones": [{"center": [3.0, 5.0], "radius": 0.4}]},  # cuts a corner
     lambda s: s.no_fly_zones[0].center == [3.0, 5.0]),
    ("single_uav", {"robots.0.safety.boundary_margin": 0.5, "robots.0.safety.boundary": False},
     lambda s: s.robots[0].safety.boundary_margin == 0.5),  # no boundary barrier: no rule
    ("campaign_scenario", {"pois.random.xi0": [3.0, 3.0]}, lambda s: s.pois.random.xi0 == [3, 3]),
]


@pytest.mark.parametrize("config,overrides,check", ACCEPTED, ids=[_id(p) for p in ACCEPTED])
def test_accepted_by_design(config, overrides, check):
    assert check(load_scenario(config, **overrides))


@pytest.mark.parametrize("name", heatmon_env.scenario.list_configs())
def test_every_packaged_config_still_loads(name):
    assert load_scenario(name).name == name


# ---------------------------------------------------------------- config files
SINGLE = (PACKAGED / "single_uav.yaml").read_text()
SINGLE_LINES = SINGLE.splitlines()
DURATION_LINE = next(i for i, s in enumerate(SINGLE_LINES) if s.startswith("duration:")) + 1

# (file name, its bytes (None: a directory, absent: no file), the message after "config: ")
FILES = [
    ("flow.yaml", b"name: x\narea: {lx: 2.5, ly: 4.5\nrobots: []\n",
     "{path}: invalid YAML at line 3, column 7: expected ',' or '}}', but got ':'"),
    ("indent.yaml", b"name: x\n  area: 1\n",
     "{path}: invalid YAML at line 2, column 7: mapping values are not allowed here"),
    ("tab.yaml", b"robots:\n\t- 1\n",
     ("{path}: invalid YAML at line 2, column 1: found character '\\t' that cannot start any"
     " token")),
    ("two.yaml", b"name: a\n---\nname: b\n",
     ("{path}: invalid YAML at line 2, column 1: expected a single document in the stream, but"
     " found another document")),
    ("control.yaml", b"name: a\nb: \"\x01\"\n",
     "{path}: invalid YAML at line 2: unacceptable character #x0001"),
    ("dup_top.yaml", (SINGLE + "duration: 10.0\n").encode(),
     (f"{{path}}: invalid YAML at line {len(SINGLE_LINES) + 1}, column 1: duplicate key"
     f" 'duration' (first at line {DURATION_LINE})")),
    ("dup_nested.yaml", b"name: x\nheat: {k_r: 1.0, k_r: 2.0}\n",
     "{path}: invalid YAML at line 2, column 18: duplicate key 'k_r' (first at line 2)"),
    ("latin1.yaml", "name: café\n".encode("latin-1"),
     "{path} is not UTF-8 text (byte 0xe9 at line 1)"),
    ("folder.yaml", None, "{path} is a directory, not a YAML file"),
    ("empty.yaml", b"", "{path} is empty; it must hold a mapping at top level"),
    ("comments.yaml", b"# nothing here\n", "{path} is empty; it must hold a mapping at top level"),
    ("list.yaml", b"- single_uav\n- uav_ugv\n", "{path} must hold a mapping at top level, got a list"),
    ("scalar.yaml", b"single_uav\n", "{path} must hold a mapping at top level, got a str"),
    ("missing.yaml", ..., "file not found: {path}"),
]


@pytest.mark.parametrize("name,content,message", FILES, ids=[f[0] for f in FILES])
def test_bad_file_is_refused_naming_it(tmp_path, name, content, message):
    path = tmp_path / name
    if content is None:
        path.mkdir()
    elif content is not ...:
        path.write_bytes(content)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert str(err.value) == "config: " + message.format(path=path)


def test_files_accepted_by_design(tmp_path):
    """A UTF-8 byte-order mark, and keys next to a YAML merge key overriding merged ones."""
    bom = tmp_path / "bom.yaml"
    bom.write_bytes(b"\xef\xbb\xbf" + SINGLE.encode())
    assert load_scenario(bom) == load_scenario("single_uav")
    merged = tmp_path / "merged.yaml"
    merged.write_text(SINGLE.replace("heat: {", "heat: &h {") + "x_heat: &x {<<: *h, k_d: 0.0}\n")
    with pytest.raises(ScenarioError, match=r"^x_heat: unknown key$"):  # parsed, then schema
        load_scenario(merged)


# ---------------------------------------------------------------- actions
BEZIER_EXPECTED = ("expected a finite array of shape (12,) or (4, 3): 4 control points (x, y, z),"
                   " each within [0, 0, 0] .. [2.5, 4.5, 3] (finite values outside are clipped;"
                   " invalid_action='hold' holds the robot)")
VELOCITY_EXPECTED = ("expected a finite array of shape (3,): (v_x, v_y, v_z) within"
                     " [-0.7, -0.7, -1] .. [0.7, 0.7, 1] (finite values outside are clipped;"
                     " invalid_action='hold' holds the robot)")
_NEG_INF_AT_7 = np.ones((4, 3))
_NEG_INF_AT_7[2, 1] = -INF

# (action mode, the bad action, the problem the message names)
BAD_ACTIONS = [
    ("bezier", np.full(12, NAN), "got nan at index 0"),
    ("bezier", np.r_[np.ones(11), INF], "got inf at index 11"),
    ("bezier", _NEG_INF_AT_7, "got -inf at index 7"),
    ("bezier", np.full(12, NAN, np.float32), "got nan at index 0"),
    ("bezier", np.ones(11), "got shape (11,)"),
    ("bezier", np.ones((1, 12)), "got shape (1, 12)"),
    ("bezier", 1.0, "got shape ()"),
    ("bezier", "up", "got 'up' (str), not numbers"),
    ("bezier", None, "got None (NoneType), not numbers"),
    ("bezier", [1.0] * 11 + [None], "got [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, ...] (list), not numbers"),
    ("bezier", np.ones(12, bool), "got a bool array, not numbers"),
    ("bezier", [[1.0, 2.0, 3.0], [1.0, 2.0]], ("got [[1.0, 2.0, 3.0], [1.0, 2.0]], not an array"
                                              " of numbers")),
    ("velocity", np.array([0.1, NAN, 0.0]), "got nan at index 1"),
    ("velocity", np.zeros(12), "got shape (12,)"),
]
CONFIG = {"bezier": "three_uav_kd1", "velocity": "single_uav"}
AGENT = {"bezier": "uav_1", "velocity": "uav_0"}


@pytest.fixture(scope="module")
def envs():
    """One env per (action mode, invalid_action), reset before each use."""
    return {(mode, inv): heatmon_env.parallel_env(CONFIG[mode], action_mode=mode,
                                                  invalid_action=inv, duration=1.0)
            for mode in CONFIG for inv in ("raise", "hold")}


def _actions(env) -> dict:
    if env.action_mode == "velocity":
        return {a: np.zeros(3) for a in env.agents}
    return {a: np.asarray(env.world.control_points[env._index[a]]).ravel() for a in env.agents}


@pytest.mark.parametrize("mode,action,problem", BAD_ACTIONS,
                         ids=[f"{m}-{p}" for m, _, p in BAD_ACTIONS])
def test_bad_action_raises_naming_agent_shape_and_bounds(envs, mode, action, problem):
    env = envs[mode, "raise"]
    env.reset(seed=0)
    before = env.state()
    acts = _actions(env)
    acts[AGENT[mode]] = action
    with pytest.raises(ValueError) as err:
        env.step(acts)
    expected = BEZIER_EXPECTED if mode == "bezier" else VELOCITY_EXPECTED
    assert str(err.value) == f"actions['{AGENT[mode]}']: {problem}; {expected}"
    assert env.world.steps == 0 and np.array_equal(env.state(), before)  # nothing happened


@pytest.mark.parametrize("mode,action,problem", BAD_ACTIONS,
                         ids=[f"{m}-{p}" for m, _, p in BAD_ACTIONS])
def test_bad_action_is_held_and_counted(envs, mode, action, problem):
    env = envs[mode, "hold"]
    _, infos = env.reset(seed=0)
    agent = AGENT[mode]
    for k in (1, 2):  # the counter rises with each invalid action
        p0 = infos[agent]["position"]
        acts = _actions(env)
        acts[agent] = action
        obs, rewards, _, _, infos = env.step(acts)
        np.testing.assert_array_equal(infos[agent]["control_points"], np.tile(p0, (4, 1)))
        assert infos[agent]["invalid_actions"] == k
        assert all(infos[a]["invalid_actions"] == 0 for a in env.agents if a != agent)
        assert infos[agent]["safety_qp_failures"] == 0
        for a in env.agents:
            assert env.observation_space(a).contains(obs[a]) and np.isfinite(rewards[a])
    env.reset(seed=0)
    _, _, _, _, infos = env.step(_actions(env))  # a new episode counts afresh
    assert infos[agent]["invalid_actions"] == 0


def test_hold_keeps_a_robot_at_rest_in_place():
    env = heatmon_env.parallel_env("single_uav", invalid_action="hold", duration=1.0)
    _, infos = env.reset(seed=0)
    p0 = infos["uav_0"]["position"]
    for _ in range(5):
        *_, infos = env.step({"uav_0": np.full(12, NAN)})
    np.testing.assert_allclose(infos["uav_0"]["position"], p0, atol=1e-9)  # starts at rest
    assert infos["uav_0"]["invalid_actions"] == 5


def test_actions_accepted_by_design():
    """Control points (4, 3) and out-of-Box finite values (clipped) are valid actions."""
    env = heatmon_env.parallel_env("single_uav", duration=1.0)
    env.reset(seed=0)
    far = np.array([[1.25, 0.3, 1.0], [9.0, -9.0, 1.0], [1.0, 1.0, 99.0], [1.0, 1.0, 1.0]])
    *_, infos = env.step({"uav_0": far})
    np.testing.assert_array_equal(infos["uav_0"]["control_points"],
                                  np.clip(far, 0.0, [2.5, 4.5, 3.0]))
    assert infos["uav_0"]["invalid_actions"] == 0
    vel = heatmon_env.parallel_env("single_uav", action_mode="velocity", duration=1.0)
    vel.reset(seed=0)
    *_, infos = vel.step({"uav_0": [5, 0, 0]})  # ints, beyond the limit: clipped to 0.7
    np.testing.assert_allclose(infos["uav_0"]["control_points"][3] - infos["uav_0"]
                               ["control_points"][0], [0.7 * 1.5, 0.0, 0.0], atol=1e-12)


@pytest.mark.parametrize("inv", ["raise", "hold"])
def test_unknown_agent_and_non_mapping_are_refused_in_both_modes(inv):
    env = heatmon_env.parallel_env("single_uav", invalid_action=inv, duration=1.0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"^actions: no agent named 'uav_9'; the agents are"
                                         r" uav_0$"):
        env.step({"uav_9": np.ones(12)})
    with pytest.raises(TypeError, match=r"^actions: must be a mapping agent -> action, got"
                                        r" ndarray$"):
        env.step(np.ones(12))
    assert env.world.steps == 0


def test_invalid_action_option_is_checked():
    with pytest.raises(ValueError, match=r"^invalid_action: must be 'raise' or 'hold', got"
                                         r" 'ignore'$"):
        heatmon_env.parallel_env("single_uav", invalid_action="ignore")
    aec = heatmon_env.env("single_uav", invalid_action="hold", duration=1.0)
    assert aec.unwrapped.invalid_action == "hold"


@pytest.mark.parametrize("change, message", [
    ({"robots.0.nmpc.k_v": NAN}, "robots.0.nmpc.k_v: must be a finite number (got nan)"),
    ({"robots.0.nmpc.dt": 2.0}, "robots.0.nmpc.dt: must be <= horizon 1.5, got 2.0"),
    ({"robots.0.nmpc.k_vv": 1.0}, "robots.0.nmpc.k_vv: unknown key"),
])
def test_nmpc_settings_pass_the_world_and_are_refused_by_the_nmpc_in_one_line(change, message):
    from agents.nmpc.config import scenario_settings

    sc = load_scenario("single_uav", **change)  # the world passes the section through
    with pytest.raises(ValueError) as err:
        scenario_settings(sc, 0)
    assert str(err.value).startswith(message) and "\n" not in str(err.value)
