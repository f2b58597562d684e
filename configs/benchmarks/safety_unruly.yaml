# The safety campaign with TVs that ignore the EV (issue 6): SMPC alone and SMPC + FMPC
# on 1000 seeded episodes of the 'safety_unruly' family, the 'safety' family whose TVs
# change lanes at their drawn time whatever is beside or behind them and never brake for
# the vehicle ahead: outside the safe set's assumption (thesis 3.3), shown for contrast.
# Run: python scripts/safety_campaign.py --suite safety_unruly --out results/safety_unruly
scenarios: ["family:safety_unruly"]
agents: [smpc, smpc_fmpc]
episodes: 1000
seed: 0
workers: 2
