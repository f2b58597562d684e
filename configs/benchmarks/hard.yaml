# Hard traffic (issue 13): the five hard families (configs/families/), each run once with
# responsible and once with non-reactive TVs, SMPC alone, SMPC + FMPC and IDM / MOBIL on
# the same seeded episodes. The measurement seeds are 1000-1199 (declared in the README
# before the run); development used seeds from 900000 on.
# Run: python scripts/hard_traffic.py --out results/hard
scenarios: [family:cut_in, family:braking, family:jam_tail, family:dense, family:mixed]
agents: [smpc, smpc_fmpc, idm]
episodes: 200
seed: 1000
workers: 2
