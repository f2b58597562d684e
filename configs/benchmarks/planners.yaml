# The planners and the IDM baseline on the four presets (the default suite, with the
# RL baselines, comes with the trained models).
scenarios: [thesis_linear_lk, thesis_bicycle_lc, thesis_curved_two_tv, random_two_lane]
agents: [smpc, smpc_fmpc, idm]
episodes: 5        # per scenario and agent
seed: 0            # seed of the first episode; episode i uses seed + i
