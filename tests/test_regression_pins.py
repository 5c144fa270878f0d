"""The packaged scenarios' results, pinned: closed-loop rollouts of the NMPC and the PTF
over their first 200 control periods (seed 0) give the stored positions, heats and period
costs to 1e-9, and the stored NMPC curves replayed through the world alone give the same
positions and heats. A change of the world's period, safety decision or heats that moves
any of them fails here; ``scripts/pin_trajectories.py`` regenerates the pins when a change
of results is intended.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from heatmon_env.heatmon_v0 import parallel_env

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("pin_trajectories",
                                               ROOT / "scripts" / "pin_trajectories.py")
pins_script = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(pins_script)

TOL = 1e-9


@pytest.fixture(scope="module")
def pins() -> dict[str, np.ndarray]:
    with np.load(pins_script.OUT) as d:
        return {k: d[k] for k in d.files}


def test_every_pinned_rollout_is_stored(pins):
    for config in pins_script.PINNED:
        for policy in pins_script.POLICIES:
            p = pins[f"{config}/{policy}/p"]
            assert p.shape[0] == pins_script.STEPS + 1
            assert pins[f"{config}/{policy}/xi"].shape[0] == pins_script.STEPS + 1
            assert np.isfinite(p).all()
        # the robots moved: a pin of a team standing still would pin nothing of the physics
        assert np.ptp(pins[f"{config}/nmpc/p"][:, :, :2], axis=0).max() > 0.05


def _close(name: str, got: np.ndarray, want: np.ndarray) -> None:
    assert got.shape == want.shape, f"{name}: shape {got.shape} != pinned {want.shape}"
    err = float(np.max(np.abs(got - want)))
    assert err <= TOL, f"{name}: max |diff| = {err:.3g} > {TOL:g} from the pinned trajectory"


@pytest.mark.parametrize("backend", ["vm", "compiled"])
@pytest.mark.parametrize("config", pins_script.PINNED)
def test_world_replay_equals_the_pins(pins, config, backend):
    """The NMPC's stored curves through the world alone (no policy in the loop), its
    period interpreted and compiled (teams with UGVs or batteries: step by step, both)."""
    cps = pins[f"{config}/{pins_script.REPLAYED}/cp"]
    env = parallel_env(config, info_mode="structured", backend=backend)
    env.reset(seed=pins_script.SEED)
    w = env.world
    p = [w.team.p.copy()]
    xi = [w.xi.copy()]
    for cp in cps:
        w.step(cp)
        p.append(w.team.p.copy())
        xi.append(w.xi.copy())
    assert w.backend == ("loop" if not w._fused else backend)
    _close(f"{config} replay positions", np.array(p), pins[f"{config}/nmpc/p"])
    _close(f"{config} replay heats", np.array(xi), pins[f"{config}/nmpc/xi"])


@pytest.mark.parametrize("policy", pins_script.POLICIES)
@pytest.mark.parametrize("config", pins_script.PINNED)
def test_closed_loop_equals_the_pins(pins, config, policy):
    got = pins_script.rollout(config, policy)
    for key in ("p", "xi", "cost"):
        _close(f"{config}/{policy} {key}", got[key], pins[f"{config}/{policy}/{key}"])
