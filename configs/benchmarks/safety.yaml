# The safety campaign (issue 6): SMPC alone and SMPC + FMPC on 1000 seeded episodes of
# the 'safety' family (configs/families/safety.yaml: 2-4 lanes, straight or curved
# roads with |K| up to 0.004 1/m, both EV models, 1-6 TVs, low-probability maneuvers
# taken). Run: python scripts/safety_campaign.py --out results/safety
scenarios: ["family:safety"]
agents: [smpc, smpc_fmpc]
episodes: 1000
seed: 0
workers: 2
