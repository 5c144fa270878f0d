"""``safety.profile: paper``: the paper's safety rows, set exactly and refused when
contradicted."""

from __future__ import annotations

import pytest

from heatmon_env.scenario import ScenarioError, load_scenario
from heatmon_env.scenario_parts import PAPER_ROWS, SafetyConfig


def test_the_profile_sets_the_rows_the_paper_prints():
    # Sec. III-F: collision rows (23) from current positions only; walls (24) and the
    # no-fly zone (32)-(34) as HOCBFs, gamma1 = gamma2 = 0.7, the cubic term of (34)
    assert PAPER_ROWS == {"collision_model": "paper", "boundary_model": "hocbf",
                          "no_fly_model": "hocbf", "class_k": "cubic",
                          "gamma1": 0.7, "gamma2": 0.7}
    s = SafetyConfig(profile="paper")
    assert {k: getattr(s, k) for k in PAPER_ROWS} == PAPER_ROWS
    d = SafetyConfig()
    assert (d.collision_model, d.boundary_model) == ("relative", "braking")  # the defaults


def test_every_robot_of_a_config_under_the_profile():
    sets = {f"robots.{j}.safety.profile": "paper" for j in range(3)}
    sc = load_scenario("three_uav_kd0", **sets)
    for r in sc.robots:
        assert {k: getattr(r.safety, k) for k in PAPER_ROWS} == PAPER_ROWS
        assert r.safety.profile == "paper"
    again = load_scenario(sc)  # a dumped scenario with the profile loads back the same
    assert again.robots[2].safety == sc.robots[2].safety


def test_a_row_repeated_with_the_same_value_is_accepted_a_different_one_refused():
    assert SafetyConfig(profile="paper", gamma1="0.70", class_k="cubic").gamma1 == 0.7
    with pytest.raises(ScenarioError) as err:
        load_scenario("single_uav", **{"robots.0.safety.profile": "paper",
                                       "robots.0.safety.collision_model": "relative"})
    msg = str(err.value)
    assert "robots.0.safety" in msg and "collision_model: profile 'paper' sets 'paper'" in msg
    assert "got 'relative'" in msg and "\n" not in msg.strip()
    with pytest.raises(ScenarioError, match=r"robots\.0\.safety\.profile: .*'paper'"):
        load_scenario("single_uav", **{"robots.0.safety.profile": "paper_rows"})


def test_no_profile_leaves_the_dump_as_before():
    """Without a profile the field is not dumped: campaign fingerprints are unchanged."""
    dump = load_scenario("single_uav").model_dump()
    assert "profile" not in dump["robots"][0]["safety"]
