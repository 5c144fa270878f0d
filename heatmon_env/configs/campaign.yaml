# Sec. VII statistical campaign (SPEC decision 10): a balanced two-factor design,
# controller x number of POIs M, with paired scenarios: replicate r of level M uses
# seed = SeedSequence([base_seed, M, r]) for every controller, so every controller meets the
# same POIs (uniform in [1, 5]^2), the same xi_0 (uniform in [0, 10]) and the same start.
#   heatmon campaign                      # 2 local worker processes, results/sec7_campaign
#   heatmon campaign --dask-local 4       # or --scheduler tcp://HOST:8786
#   heatmon analyze results/sec7_campaign
name: sec7_campaign
description: NMPC vs PTF, single UAV, M in {5, 7, 9}, 30 paired replicates, T = 150 s
scenario: campaign_scenario.yaml        # relative to this file (or the working directory)
controllers:
  - nmpc
  - name: ptf
    policy: ptf
    kwargs_file: ptf_tuned.yaml         # written by scripts/tune_ptf.py (V matched at M = 5)
  # a learned policy as a third level:
  # - {name: learned, policy: "learned:models/ppo_campaign"}
M: [5, 7, 9]
replicates: 30
duration: 150.0
base_seed: 7
# radius: 0.4                           # coverage radius rho of the metrics (default: the
#                                       # scenario's coverage_radius, 0.4 m)
