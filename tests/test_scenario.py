"""Scenario validation: every bad input gets an error naming the field and the range;
packaged configs by name from any working directory."""

from pathlib import Path

import pytest
import yaml

from heatmon_env import ScenarioError, load_scenario
from heatmon_env.scenario import list_configs

CHECKOUT = Path(__file__).resolve().parent.parent
PACKAGED = CHECKOUT / "heatmon_env" / "configs"


def base() -> dict:
    return yaml.safe_load((PACKAGED / "single_uav.yaml").read_text())


@pytest.mark.parametrize("name", list_configs())
def test_configs_load(name):
    sc = load_scenario(name)
    assert sc.name == name  # the file's stem, or its own name field
    assert sc.n_substeps == 10 and sc.control_dt == 0.05 and sc.horizon == 1.5


def test_list_configs_names_every_packaged_scenario():
    names = list_configs()
    files = {p.stem: yaml.safe_load(p.read_text()) for p in PACKAGED.glob("*.yaml")}
    assert names == sorted(n for n, d in files.items() if "robots" in d)
    others = set(files) - set(names)  # campaign designs and the PTF gains, nothing else
    assert others == {n for n, d in files.items() if "controllers" in d} | {"ptf_tuned"}
    assert {"campaign", "ptf_tuned"} <= others
    assert {"single_uav", "uav_ugv", "three_uav_kd1", "campaign_scenario"} <= set(names)


def test_name_resolves_from_any_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    sc = load_scenario("single_uav")
    assert sc == load_scenario(PACKAGED / "single_uav.yaml")
    # the documented path configs/... is the checkout's link to the packaged folder
    assert (CHECKOUT / "configs").resolve() == PACKAGED.resolve()
    assert sc == load_scenario(CHECKOUT / "configs" / "single_uav.yaml")
    with pytest.raises(ScenarioError, match="file not found"):
        load_scenario("configs/single_uav.yaml")  # a relative path stays a path


def test_unknown_name_lists_the_available_ones_in_one_line():
    with pytest.raises(ScenarioError) as err:
        load_scenario("singel_uav")
    msg = str(err.value)
    assert "\n" not in msg and "no packaged scenario named 'singel_uav'" in msg
    assert msg.endswith("available: " + ", ".join(list_configs()))
    with pytest.raises(ScenarioError, match="no packaged scenario named 'campaign'"):
        load_scenario("campaign")  # packaged, but a campaign design


def test_mapping_and_scenario_inputs():
    sc = load_scenario(base())
    assert load_scenario(sc) == sc and load_scenario(sc) is not sc
    with pytest.raises(ScenarioError, match="expected a name, a path, a mapping or a Scenario"):
        load_scenario(42)


def test_paper_parameters_single_uav():
    sc = load_scenario("single_uav")
    r = sc.robots[0]
    assert (sc.area.lx, sc.area.ly, sc.area.lz) == (2.5, 4.5, 3.0)
    assert (r.a_max, r.v_xy_max, r.K1, r.K2) == (2.0, 0.7, 50.0, 10.0)
    from agents.nmpc.config import scenario_settings

    c = scenario_settings(sc, 0)  # the NMPC's section, passed through by the world
    assert (c.k_z, c.k_v, c.k_u, c.k_r) == (1.0, 0.2, 0.0, 0.0)
    assert c.acc_continuity
    h = sc.heat
    assert (h.sigma_min, h.sigma_max, h.k_r, h.k_d, h.k_sigma) == (0.1, 0.5, 1.0, 1.0, 0.314)
    assert sc.pois.xi0 == 5.0 and sc.duration == 150.0 and sc.pois.count == 5


def test_overrides_dotted():
    sc = load_scenario("three_uav_kd1", **{"heat.k_d": 0.0, "duration": 10})
    assert sc.heat.k_d == 0.0 and sc.duration == 10
    sc = load_scenario("campaign_scenario", **{"pois.random.count": 7})
    assert sc.pois.count == 7
    sc = load_scenario("three_uav_kd1", **{"robots.1.a_max": 1.5})
    assert [r.a_max for r in sc.robots] == [2.0, 1.5, 2.0]


@pytest.mark.parametrize("key,pattern", [
    ("robots.3.a_max", r"robots\.3\.a_max: robots has 1 item\(s\), none at index '3'"),
    ("robots.x.a_max", r"robots\.x\.a_max: robots has 1 item\(s\), none at index 'x'"),
    ("duration.x", r"duration\.x: duration is a value \(150\.0\), not a mapping or list"),
    ("heat.k_dd", r"heat\.k_dd: unknown key"),
])
def test_bad_override_names_the_key(key, pattern):
    with pytest.raises(ScenarioError, match=pattern):
        load_scenario("single_uav", **{key: 1.0})


def _mutate(path: str, value):
    d = base()
    node = d
    keys = path.split(".")
    for k in keys[:-1]:
        node = node[int(k)] if isinstance(node, list) else node[k]
    last = keys[-1]
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value
    return d


BAD = [
    ("heat.sigma_min", -0.1, r"heat\.sigma_min: must be >= 0\.001 and <= 100000"),
    ("heat.sigma_max", 0.05, r"heat\.sigma_max: must be > heat\.sigma_min"),
    ("pois.positions", [], r"M = 0"),
    ("pois.positions.0", [3.0, 0.5], r"pois\.positions\.0: must lie in the area"),
    ("robots.0.start", [5.0, 1.0, 1.0], r"robots\.0\.start: must lie in the area"),
    ("heat.k_d", [1.0, 1.0], r"heat\.k_d: needs one value per POI \(5\)"),
    ("physics_dt", 0.03, r"physics_dt: must divide control_dt"),
    ("robots.0.a_max", "fast", r"robots\.0\.a_max"),
    ("robots.0.kind", "boat", r"robots\.0"),
    ("control_dt", -1.0, r"^control_dt: must be > 0 and <= 1e\+06 \(got -1\.0\)$"),
]


@pytest.mark.parametrize("path,value,pattern", BAD)
def test_bad_input_names_field(path, value, pattern):
    with pytest.raises(ScenarioError, match=pattern):
        load_scenario(_mutate(path, value))


def test_unknown_key():
    d = base()
    d["robots"][0]["wings"] = 4
    with pytest.raises(ScenarioError, match=r"robots\.0\.wings: unknown key"):
        load_scenario(d)
    d = base()
    d["colour"] = "red"
    with pytest.raises(ScenarioError, match=r"colour: unknown key"):
        load_scenario(d)


def test_start_or_poi_in_no_fly_zone():
    d = base()
    d["no_fly_zones"] = [{"center": [1.25, 0.4], "radius": 0.3}]
    with pytest.raises(ScenarioError, match=r"robots\.0\.start: lies inside no_fly_zones\.0 "):
        load_scenario(d)
    d = base()
    d["no_fly_zones"] = [{"center": [2.0, 4.0], "radius": 0.3}]
    with pytest.raises(ScenarioError, match=r"pois\.positions\.4: lies inside no_fly_zones"):
        load_scenario(d)
    d["no_fly_zones"][0]["covers_pois"] = True  # the paper's V-A occlusion test
    assert load_scenario(d).no_fly_zones[0].radius == 0.3


def test_missing_file():
    with pytest.raises(ScenarioError, match="file not found"):
        load_scenario("configs/nope.yaml")
