# The planner in highway-env's own traffic (issue 7): highway-v0's IDM / MOBIL vehicles,
# at its default density and at 1.5x, on 3 and 4 lanes, through the stock adapter
# (gridmpc_env/stock.py, configs/stock/highway.yaml). `ppo` picks models/ppo_stock_<n>lanes.zip,
# trained on highway-fast-v0 with the same lanes (the same interface, 10x faster to simulate).
# Run: gridmpc-bench --suite stock_highway --out results/stock
scenarios:
  - "highway-v0:lanes_count=3"
  - "highway-v0:lanes_count=3:vehicles_density=1.5"
  - "highway-v0:lanes_count=4"
  - "highway-v0:lanes_count=4:vehicles_density=1.5"
agents: [smpc_fmpc, smpc, idm, ppo]
episodes: 30
seed: 0
workers: 2
