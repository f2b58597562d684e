# RL in hard traffic (issue 16): the five hard families with the thesis' TV bounds, each
# with responsible and with non-reactive TVs; the RL baselines raw and behind the shield
# (shield:<agent>, the FMPC's certificate) beside SMPC + FMPC, SMPC alone and IDM / MOBIL
# on the same seeded episodes. Each shielded agent runs twice: with the default
# (shield_search 0: the agent's action or the failsafe) and with the minimal-intervention
# search (shield_search 2, opt-in since affe9df).
# Seeds 13000-13099, declared in the README before the run (after the run on 12000-12099):
# apart from the failsafe campaign's (4000-4999), development (from 900000), RL validation
# (from 100000) and RL training (from 10^7). The earlier runs, on 5000-5099 (PPO only; it
# found the shield's unchecked first step), 6000-6099 (PPO, no SAC; the first shield_search
# found its blended steering), 7000-7099 (one shield:sac episode, 7047, flagged: the in-lane
# replan solved without the acceptance margin, fixed in 1f437b4), 8000-8099 (every agent at
# 080c30e, SAC seed 0; its emergency steps led to the plan-stop window), 9000-9099 (every
# agent at d1f5d99; the search flagged once, 9010, and left the road once, 9040, fixed in
# 74b25df), 10000-10099 (every agent at 74b25df), 11000-11099 (every agent at e0e6772;
# 74 steps lost the certificate after it was held, classified in
# docs/results/certificate_lost_causes_11000.md) and 12000-12099 (every agent at 4aae44c;
# 4 steps lost it, none SMPC + FMPC's: docs/results/certificate_lost_causes_12000.md),
# have been looked at, so their seeds are development cases now (docs/rl.md; the rows stay
# in docs/results/runs/rl_hard_5000 ... rl_hard_11000, 12000's in docs/results/runs/rl_hard
# until the next run replaces it).
# shield:idm: the failsafe behind a rule-based driver too (IDM / MOBIL, which is at fault in
# a few hard episodes alone).
# Run: gridmpc-bench --suite rl_hard --out results/rl_hard
scenarios: [family:cut_in, family:braking, family:jam_tail, family:dense, family:mixed]
agents: [ppo, shield:ppo, shield:ppo:shield_search=2, sac, shield:sac, shield:sac:shield_search=2, shield:idm, shield:idm:shield_search=2, smpc_fmpc, smpc, idm]
episodes: 100
seed: 13000
workers: 2
