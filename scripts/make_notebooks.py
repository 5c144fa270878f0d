"""Write the notebooks in ``notebooks/`` (outputs stripped) from the cell sources below.

Run: ``.venv/bin/python scripts/make_notebooks.py``. Every notebook reads
``HEATMON_FAST=1`` (set by the tests) to run at reduced durations.
"""

from __future__ import annotations

from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

ROOT = Path(__file__).resolve().parents[1]

SETUP = '''import os
from pathlib import Path

# run from the repository root whatever the notebook's folder
ROOT = Path.cwd() if (Path.cwd() / "configs").exists() else Path.cwd().parent
os.chdir(ROOT)
FAST = os.environ.get("HEATMON_FAST") == "1"   # the test suite runs every notebook fast
import numpy as np
import matplotlib
import matplotlib.pyplot as plt
'''

NOTEBOOKS = {
    "01_quickstart.ipynb": [
        ("md", "# heatmon quick start\n\nMake the environment, run the reset/step loop, render a "
               "frame, and plug in a policy."),
        ("code", SETUP),
        ("code", '''import heatmon_env

env = heatmon_env.parallel_env("configs/single_uav.yaml", render_mode="rgb_array", duration=5.0)
observations, infos = env.reset(seed=0)
agent = env.possible_agents[0]
print("agents:", env.possible_agents)
print("observation space:", env.observation_space(agent))
print("action space (4 control points, world frame):", env.action_space(agent))
print("heats from the ground station:", infos[agent]["xi"])'''),
        ("md", "## The loop with random actions\n\nThe reward is the shared team stage cost "
               "$-\\int \\xi^T H \\xi\\, dt$ over each control period."),
        ("code", '''total = 0.0
while env.agents:
    actions = {a: env.action_space(a).sample() for a in env.agents}
    observations, rewards, terminations, truncations, infos = env.step(actions)
    total += rewards[agent]
print(f"return {total:.2f}; QP interventions:", int(infos[agent]["safety_total_interventions"]))
print("safety layer since reset:", env.structured_infos[agent]["safety"]["totals"])
plt.imshow(env.render()); plt.axis("off"); plt.show()'''),
        ("md", "## Plug in a policy\n\nA policy maps one agent's observation and info to its "
               "action; `make_policy` builds one per agent. The PTF baseline commands "
               "velocities, so the environment is made in the policy's action mode."),
        ("code", '''from agents import make_policy

for name in ("ptf", "nmpc"):
    team = make_policy(name, env.possible_agents)
    env = heatmon_env.parallel_env("configs/single_uav.yaml", action_mode=team.action_mode,
                                   duration=3.0 if FAST else 20.0)
    observations, infos = env.reset(seed=0)
    team.reset(env, seed=0)
    total = 0.0
    while env.agents:
        observations, rewards, _, _, infos = env.step(team.act(observations, infos))
        total += rewards[agent]
    print(f"{name}: return {total:.1f}, final heats {np.round(env.world.xi, 2)}")'''),
    ],
    "02_reproduce_paper.ipynb": [
        ("md", "# The paper's scenarios (Sec. V-VI)\n\nEach scenario of `configs/` under the "
               "NMPC, with the figures of the paper's Fig. 4-8. `FAST` shortens every run."),
        ("code", SETUP),
        ("code", '''from IPython.display import Image, display
from heatmon.rollout import simulate
from heatmon.plots import plot_rollout

OUT = Path("runs/notebook_paper")
DURATION = 4.0 if FAST else 150.0
SCENARIOS = ["single_uav", "single_uav_nofly", "uav_ugv", "three_uav_static", "three_uav_kd0",
             "three_uav_kd1", "two_uav_experiment"]
if FAST:
    SCENARIOS = ["single_uav", "three_uav_static"]'''),
        ("code", '''results = {}
for name in SCENARIOS:
    traj = simulate(f"configs/{name}.yaml", "nmpc", duration=DURATION, seed=0)
    metrics = traj.metrics()
    results[name] = metrics
    files = plot_rollout(traj, metrics, OUT / name)
    print(f"{name}: T_n = {metrics.T_n:.3f}, T_o = {metrics.T_o:.3f}, V = {metrics.V:.3f}")
    for f in files[:2]:
        display(Image(filename=str(f)))'''),
        ("md", "Table II reports, for three UAVs and five POIs, the per-POI covered fraction "
               "$T_n(i)/T$ and the longest uncovered interval $\\max T_f(i)/T$:"),
        ("code", '''for name in ("three_uav_kd0", "three_uav_kd1"):
    if name in results:
        print(name, "T_n/T:", np.round(results[name].T_n_i, 3),
              "max T_f/T:", np.round(results[name].T_f_max_i, 3))'''),
    ],
    "03_campaign_analysis.ipynb": [
        ("md", "# A statistical campaign (Sec. VII)\n\nA small paired campaign, then the "
               "analysis: Kolmogorov-Smirnov per cell, two-way ANOVA with interaction, simple "
               "main effects, box and interaction plots. The full design is "
               "`configs/campaign.yaml` (`heatmon campaign`)."),
        ("code", SETUP),
        ("code", '''from heatmon import campaign

design = campaign.load_design("configs/campaign.yaml", replicates=2 if FAST else 5,
                              duration=4.0 if FAST else 60.0, M=[3, 5] if FAST else [5, 7, 9])
tasks = campaign.build_tasks(design)  # one typed CampaignTask per run, paired seeds
print(design.n_runs, "runs; the first:", tasks[0].run_id, "seed", tasks[0].seed)
out = Path("runs/notebook_campaign")
summary = campaign.run_campaign(design, out, workers=2, force=True, progress=False)
with campaign.ResultStore(out / "results.sqlite") as store:
    row = store.rows()[0]  # a typed RunResult, one SQLite column per field
print(row.run_id, "V =", round(row.V, 3), "solves:", row.solve_count)
df = campaign.load_results(out)
df[["controller", "M", "replicate", "T_f", "T_n", "T_o", "V"]].head()'''),
        ("code", '''campaign.anova_table(df)'''),
        ("code", '''report = campaign.analyze(out)
from IPython.display import Image, display
for png in sorted(out.glob("*.png")):
    display(Image(filename=str(png)))'''),
    ],
    "04_train_rl.ipynb": [
        ("md", "# Training a learned policy\n\nPPO (stable-baselines3) on the single-UAV "
               "random-POI scenario, trained against the environment's reward on the batched "
               "env (`heatmon_env.vector_env`: B copies of the scenario in numpy arrays, one "
               "slot per agent per copy), then compared with PTF on held-out seeds."),
        ("code", SETUP),
        ("md", "## The batched env\n\nAn SB3 `VecEnv`: `seed(s)` then `reset()` gives copy "
               "`e` the episode of `reset(seed=s + e)`; a copy whose episode ends resets "
               "itself. `agents.rl.batched` adds normalised actions in $[-1, 1]$ and an "
               "optional action hold (one decision per K control periods)."),
        ("code", '''from agents.rl.batched import make_batched_vec_env

venv = make_batched_vec_env("campaign_scenario", 8, action_mode="velocity", action_hold=5,
                            monitor=False, duration=10.0)
venv.seed(0)
obs = venv.reset()
obs, rewards, dones, infos = venv.step(np.zeros((venv.num_envs, 3), np.float32))
print(venv.num_envs, "slots, observation", obs.shape[1:], "action", venv.action_space)
print("reward of one decision (5 periods) per copy:", np.round(rewards, 2))
venv.close()'''),
        ("md", "## Training\n\n`train` runs PPO on that env (`vector=True`, the default). "
               "Every evaluation plays the deterministic policy on the same held-out episodes "
               "(seeds `seed + 10000`, ...); their heat cost $\\int \\xi^T H \\xi\\, dt$ "
               "(the return divided by $-$`reward_scale`) is drawn against the env steps in "
               "`learning_curve.png`, with the NMPC's, the PTF's and hovering's cost on the "
               "same episodes as horizontal lines (measured once, before training). "
               "`poi_order=\"heat\"` shows the learner the POIs hottest first: the POIs are "
               "random, and that view is what makes them learnable (`docs/learned.md`)."),
        ("code", '''import json

from IPython.display import Image, display
from agents.rl.train import train

model_dir = train("configs/campaign_scenario.yaml", algo="ppo",
                  timesteps=2048 if FAST else 400_000, seed=0, out="runs/notebook_ppo",
                  n_envs=8 if FAST else 64, action_hold=5, n_steps=64 if FAST else 32,
                  batch_size=256, eval_freq=1024 if FAST else 50_000, n_eval_episodes=2,
                  duration=10.0 if FAST else 60.0, poi_order="heat", progress_bar=not FAST)
meta = json.loads((model_dir / "train_config.json").read_text())
print("saved", model_dir, f"({meta['timesteps']} steps, {meta['env_steps_per_s']:.0f} steps/s)")
for name, ref in meta["references"].items():
    print(f"reference {name}: heat cost {ref['mean']:.4g} on seeds {meta['eval_seeds']}")
display(Image(filename=str(model_dir / "learning_curve.png")))'''),
        ("code", '''from heatmon.rollout import simulate

rows = []
for seed in (100, 101) if FAST else range(100, 110):
    for policy in (f"learned:{model_dir}", "ptf"):
        traj = simulate("configs/campaign_scenario.yaml", policy, duration=5.0 if FAST else 60.0,
                        seed=seed)
        m = traj.metrics()
        rows.append((policy.split(":")[0], seed, m.T_f, m.T_n, m.T_o, m.V, np.sum(traj.cost)))
for r in rows:
    print("%-8s seed %d  T_f %.2f  T_n %.3f  T_o %.3f  V %.3f  heat cost %.4g" % r)'''),
    ],
}


def build() -> None:
    out = ROOT / "notebooks"
    out.mkdir(exist_ok=True)
    for name, cells in NOTEBOOKS.items():
        nb = new_notebook()
        nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                     "language": "python"}
        nb.cells = [new_markdown_cell(src) if kind == "md" else new_code_cell(src)
                    for kind, src in cells]
        nbformat.write(nb, out / name)
        print("written", out / name)


if __name__ == "__main__":
    build()
