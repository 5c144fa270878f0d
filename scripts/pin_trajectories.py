"""Write the regression pins of the packaged scenarios: ``tests/data/regression_pins.npz``.

For every scenario in ``PINNED`` and both model-based policies (NMPC, PTF), one closed-loop
rollout of ``STEPS`` control periods from seed 0: the positions and heats at every control
instant, the period costs and the control points the world received. The test
``tests/test_regression_pins.py`` replays the same rollouts and the control points through
the world alone and compares them to 1e-9. Regenerate the pins only when a change of the
results is intended (and say so in CHANGELOG.md)::

    python scripts/pin_trajectories.py            # every pinned scenario
    python scripts/pin_trajectories.py --check    # compare only, write nothing
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "tests" / "data" / "regression_pins.npz"
STEPS = 200  # control periods per rollout (10 s at control_dt = 0.05 s)
SEED = 0
POLICIES = ("nmpc", "ptf")
REPLAYED = "nmpc"  # whose control points are stored for the replay through the world
#: the paper's scenarios (Sec. V-VII) and the packaged extension and ladder scenarios
PINNED = ("single_uav", "single_uav_nofly", "single_uav_nofly_center", "three_uav_kd0",
          "three_uav_kd1", "three_uav_static", "uav_ugv", "two_uav_experiment",
          "campaign_scenario", "single_poi", "three_uav_battery", "single_uav_events",
          "three_uav_consensus")


def rollout(config: str, policy: str) -> dict[str, np.ndarray]:
    """One pinned rollout: positions (K+1, N, 3), heats (K+1, M), costs (K+1,) and, for
    ``REPLAYED``, the control points (K, N, 4, 3) the world received."""
    from heatmon.rollout import simulate

    calls = iter(range(STEPS + 1))  # the run stops before its (STEPS + 1)-th step

    tr = simulate(config, policy, seed=SEED, stop=lambda: next(calls) == STEPS)
    if tr.p.shape[0] != STEPS + 1:
        raise RuntimeError(f"{config}/{policy}: {tr.p.shape[0] - 1} steps, expected {STEPS}")
    out = {"p": tr.p, "xi": tr.xi, "cost": tr.cost}
    if policy == REPLAYED:  # the world-only replay needs the curves of one policy
        out["cp"] = tr.control_points[:STEPS]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare to the stored pins only")
    ap.add_argument("--only", nargs="*", default=None, help="scenarios (default: all pinned)")
    args = ap.parse_args(argv)
    names = args.only or list(PINNED)
    arrays: dict[str, np.ndarray] = {}
    if OUT.exists():
        with np.load(OUT) as old:
            arrays = {k: old[k] for k in old.files}
    worst = 0.0
    for config in names:
        for policy in POLICIES:
            res = rollout(config, policy)
            for key, val in res.items():
                name = f"{config}/{policy}/{key}"
                if args.check and name in arrays:
                    err = float(np.max(np.abs(arrays[name] - val))) if val.size else 0.0
                    worst = max(worst, err)
                    print(f"{name}: max |diff| = {err:.3g}")
                arrays[name] = val
    if args.check:
        print(f"worst {worst:.3g}")
        return 0 if worst <= 1e-9 else 1
    OUT.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(OUT, **arrays)
    print(f"wrote {OUT.relative_to(ROOT)} ({OUT.stat().st_size / 1e3:.0f} kB, {len(arrays)} arrays)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
