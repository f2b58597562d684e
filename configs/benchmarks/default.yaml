# The default suite (the README's main job): the three thesis presets and random traffic,
# every agent on the same seeded episodes. The planners and IDM against the committed
# RL baselines, raw and behind the FMPC shield (shield:<agent>); ppo / sac pick
# models/<algo>_<EV model>.zip (point mass for thesis_linear_lk and random_two_lane,
# bicycle for the two bicycle presets).
scenarios: [thesis_linear_lk, thesis_bicycle_lc, thesis_curved_two_tv, random_two_lane]
agents: [smpc, smpc_fmpc, idm, ppo, sac, "shield:ppo", "shield:sac"]
episodes: 5               # per thesis preset and agent (they differ only in the TV noise)
episodes_per_scenario:
  - scenario: random_two_lane
    episodes: 100         # random traffic: enough episodes for a collision rate
seed: 0                   # episode i uses seed + i
workers: 2                # parallel episodes (2 cores)
