# PTF gains for the Sec. VII campaign, written by scripts/tune_ptf.py:
# v_max matches the NMPC's mean velocity V at M = 5.
# Tuning history (4 paired M = 5 scenarios x 60 s, seed stream base_seed + 1, 2026-12-14):
#  1. NMPC target V = 0.568 m/s (per-scenario values in nmpc_V_runs below);
#  2. the gain k alone saturates at V ~ 0.41 (k = 64 ... 16384: the robot dwells at POIs);
#  3. beta (reward fall rate while visited) over 0.5 ... 8: V peaks at 0.547 for beta = 4;
#  4. with beta = 4 fixed, v_max (norm saturation) bisected to V = 0.568: this file.
# Commands: tune_ptf.py; --target-v 0.5681 --param beta --grid 0.5 1 2 4 8;
#   --target-runs <nmpc_V_runs> --fixed beta=4 --param v_max --grid 0.7 0.8 0.95 --refine 2
# Rerun when agents/ptf.py or agents/nmpc.py change (the PTF defaults were k = 100,
# width = 0.5, visit = hard, rise = linear at tuning time).
policy: ptf
kwargs:
  beta: 4
  v_max: 0.7737345681070676
tuning:
  status: tuned
  goal: mean V of the PTF = mean V of the NMPC at M = 5
  target_V_nmpc: 0.5681232915198009
  nmpc_V_runs:
  - 0.5991312489404861
  - 0.5452911971783213
  - 0.543333243274821
  - 0.5847374766855754
  achieved_V: 0.5679038063456249
  param: v_max
  M: 5
  scenarios: 4
  duration: 60.0
  base_seed: 8
  evaluations:
  - v_max: 0.7
    V: 0.5474196064359277
    V_runs:
    - 0.5666538783881624
    - 0.6098982818697379
    - 0.41024123725588274
    - 0.6028850282299276
  - v_max: 0.7483314773547882
    V: 0.5625750300053513
    V_runs:
    - 0.5834140345167903
    - 0.6347853436362499
    - 0.4222177055893573
    - 0.6098830362790075
  - v_max: 0.7737345681070676
    V: 0.5679038063456249
    V_runs:
    - 0.594640973331387
    - 0.6402445783841046
    - 0.4264957329941498
    - 0.6102339406728577
  - v_max: 0.8
    V: 0.5730621811446482
    V_runs:
    - 0.6010640393892349
    - 0.6464342516385778
    - 0.43527065516395774
    - 0.6094797783868224
  - v_max: 0.95
    V: 0.5840897242347243
    V_runs:
    - 0.6286690539560991
    - 0.6579796423213545
    - 0.43956133914763573
    - 0.6101488615138081
  written_at: '2026-12-14T00:13:11+00:00'
  command: python scripts/tune_ptf.py --target-runs 0.5991312489404861 0.5452911971783213
    0.543333243274821 0.5847374766855754 --fixed beta=4 --param v_max --grid 0.7 0.8
    0.95 --refine 2
