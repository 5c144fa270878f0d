# The Sec. VII comparison with a learned policy as a third level of the controller factor
# (docs/campaign.md, docs/learned.md): the same scenario, seeds, NMPC and tuned PTF as the
# main design (campaign.yaml), so the three levels meet the same paired scenarios at every M.
# The learned level is the one family model (models/ppo_family: a set network over the POIs,
# trained on M = 3 ... 9), so one model serves every M. A model trained for one M only is
# named per level with {M} (replaced by each run's M), e.g.
#   - {name: learned, policy: "learned:models/ppo_campaign_M{M}"}
#   heatmon campaign --config campaign_learned --out results/sec7_learned
#   heatmon campaign --config campaign_learned --replicates 2 --duration 10 --out results/quick
name: sec7_learned
description: NMPC vs PTF vs a learned policy (PPO, one model for every M), single UAV, M = 5, 7, 9, 30 paired replicates, T = 150 s
scenario: campaign_scenario.yaml
controllers:
  - nmpc
  - name: ptf
    policy: ptf
    kwargs_file: ptf_tuned.yaml
  - name: learned
    policy: "learned:models/ppo_family"   # the shipped family model (relative to the working directory)
M: [5, 7, 9]
replicates: 30
duration: 150.0
base_seed: 7
