# The failsafe campaign (issue 14): the five hard families with both TV bound presets
# (configs/tv_bounds: thesis, realistic), each run with responsible and with non-reactive
# TVs, SMPC + FMPC beside SMPC alone and IDM / MOBIL on the same seeded episodes. The
# evaluation seeds are 4000-4999, declared in the README before the run (2000-2999 and
# 3000-3999 were spent: runs on them found the failures fixed since); development uses
# seeds from 900000 on, and the hard suite's 1000-1199 were measured before the change.
# Run: python scripts/failsafe_campaign.py --out results/failsafe
scenarios:
  - family:cut_in:tv_bounds=thesis
  - family:braking:tv_bounds=thesis
  - family:jam_tail:tv_bounds=thesis
  - family:dense:tv_bounds=thesis
  - family:mixed:tv_bounds=thesis
  - family:cut_in:tv_bounds=realistic
  - family:braking:tv_bounds=realistic
  - family:jam_tail:tv_bounds=realistic
  - family:dense:tv_bounds=realistic
  - family:mixed:tv_bounds=realistic
agents: [smpc_fmpc, smpc, idm]
episodes: 1000
seed: 4000
workers: 2
