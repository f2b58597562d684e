# Seeded random traffic for the kinematic-bicycle EV (eq. 2.7) on a two-lane road that
# is straight for 200 m and then curves with K = 0.002 1/m (the thesis 4.1.3 road):
# the RL baselines for the bicycle presets train here. Traffic as in random_two_lane.
name: random_curved_bicycle
duration: 40.0            # [s]
road:
  lanes: 2
  lane_width: 3.5         # [m]
  length: 1500.0          # [m] along the right edge
  curve_start: 200.0      # [m]
  curvature: 0.002        # [1/m], turning left
ego:
  model: bicycle
  s: 10.0                 # [m]
  speed: 26.0             # [m/s]
  d: 1.75                 # [m]
  heading: 0.0            # [rad]
  reference_speed: 30.0   # [m/s]
traffic:
  count: [1, 4]           # number of TVs, inclusive
  s_ahead: [25.0, 200.0]  # initial distance ahead of the EV [m]
  speed: [22.0, 28.0]     # [m/s]
  p_lc: [0.0, 0.4]        # told LC probability
  maneuver_start: [0.0, 10.0]  # [s]
  min_gap: 15.0           # bumper gap at reset [m]
tv_behaviour:
  responsible: true       # IDM following and MOBIL's gap check (gridmpc_env/tv_rules.py)
