# The planner in highway-env's own traffic (issue 7): highway-v0's IDM / MOBIL vehicles,
# at its default density and at 1.5x, on 3 and 4 lanes, through the stock adapter
# (gridmpc_env/stock.py, configs/stock/highway.yaml). `ppo` picks models/ppo_stock_<n>lanes.zip,
# trained on highway-fast-v0 with the same lanes (the same interface, 10x faster to simulate);
# `sac`, which has no model trained there, the mixture-trained models/sac_bicycle.zip
# (highway-env's ego is a bicycle; the road observation fits any lane count), as does
# `sb3:models/ppo_bicycle.zip` for PPO. Every RL agent raw and behind the shield, with and
# without the search (issue 16).
# Seeds 23000-23019 for the next run (declared in docs/safety.md): the declared run on
# 22000-22019 with the models committed now is in docs/results/runs/stock_22000, the one on
# 20000-20019 in docs/results/runs/stock, the SAC --select chose (raw and shielded) on
# 21000-21019 in stock_sac_21000, the earlier ones on 0-19 in stock_0 / stock_rl_0; all have
# been looked at.
# highway-env's traffic keeps no declared TV bounds: no monitor here; collisions carry the
# stock adapter's contact classes (who hit whom).
# Run: gridmpc-bench --suite stock_highway --out results/stock
scenarios:
  - "highway-v0:lanes_count=3"
  - "highway-v0:lanes_count=3:vehicles_density=1.5"
  - "highway-v0:lanes_count=4"
  - "highway-v0:lanes_count=4:vehicles_density=1.5"
agents: [smpc_fmpc, smpc, idm, ppo, shield:ppo, shield:ppo:shield_search=2, sac, shield:sac, shield:sac:shield_search=2, sb3:models/ppo_bicycle.zip, shield:sb3:models/ppo_bicycle.zip, shield:idm]
episodes: 20
seed: 23000
workers: 2
