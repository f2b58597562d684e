# Collision campaign on random traffic (TVs sometimes take their low-probability lane
# change): the SMPC alone against SMPC + FMPC on the same seeded episodes. The thesis'
# guarantee (3.6.1) says SMPC + FMPC never collides while TVs stay within their bounds.
scenarios: [random_two_lane]
agents: [smpc, smpc_fmpc]
episodes: 300
seed: 0
workers: 2
