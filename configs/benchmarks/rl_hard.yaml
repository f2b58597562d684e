# RL in hard traffic (issue 16): the five hard families with the thesis' TV bounds, each
# with responsible and with non-reactive TVs; the RL baselines raw and behind the shield
# (shield:<agent>, the FMPC's certificate) beside SMPC + FMPC, SMPC alone and IDM / MOBIL
# on the same seeded episodes. Seeds 6000-6099, declared in the README before the run:
# apart from the failsafe campaign's (4000-4999), development (from 900000), RL
# validation (from 100000) and RL training (from 10^7). The first run, on 5000-5099 at
# 596548c (PPO only), found the shield's unchecked first step (docs/rl.md); those
# episodes have been looked at, so they are development cases now.
# Needs the RL baselines on the road observation: sac and shield:sac join when SAC's
# successor is committed (the 2-lane SAC is refused here, naming the interface).
# shield:idm: the failsafe behind a rule-based driver too (IDM / MOBIL, which is at fault in
# a few hard episodes alone).
# Run: gridmpc-bench --suite rl_hard --out results/rl_hard
scenarios: [family:cut_in, family:braking, family:jam_tail, family:dense, family:mixed]
agents: [ppo, shield:ppo, shield:idm, smpc_fmpc, smpc, idm]
episodes: 100
seed: 6000
workers: 2
