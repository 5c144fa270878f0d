# The Sec. VII comparison with a learned policy as a third level of the controller factor
# (docs/campaign.md, docs/learned.md): the same scenario, seeds, NMPC and tuned PTF as the
# main design (campaign.yaml), so the three levels meet the same paired scenarios.
# A learned policy sees a fixed number of POIs: its model must have been trained on
# campaign_scenario with that M. The shipped model is the M = 5 one, hence M = [5] here;
# with one model per level, name them with {M} (replaced by each run's M), e.g.
#   - {name: learned, policy: "learned:models/ppo_campaign_M{M}"}   and   M: [5, 7, 9]
#   heatmon campaign --config campaign_learned --out results/sec7_learned
#   heatmon campaign --config campaign_learned --replicates 2 --duration 10 --out results/quick
name: sec7_learned
description: NMPC vs PTF vs a learned policy (PPO), single UAV, M = 5, 30 paired replicates, T = 150 s
scenario: campaign_scenario.yaml
controllers:
  - nmpc
  - name: ptf
    policy: ptf
    kwargs_file: ptf_tuned.yaml
  - name: learned
    policy: "learned:models/ppo_campaign"   # the shipped model (relative to the working directory)
M: [5]
replicates: 30
duration: 150.0
base_seed: 7
