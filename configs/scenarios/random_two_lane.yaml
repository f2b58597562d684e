# Seeded random traffic on a straight two-lane road, for RL training and campaigns:
# 1-4 TVs ahead of the EV, random lanes, gaps and speeds, told LC probabilities in
# [0, 0.4], and an actual maneuver drawn from them (so TVs sometimes take their
# low-probability maneuver) starting at a random time. The TVs are responsible road
# users: they brake for the vehicle ahead and start a lane change only into a gap that
# passes MOBIL's safety criterion, as the failsafe's safe set assumes (thesis 3.3).
name: random_two_lane
duration: 40.0            # [s]
ego:
  model: point_mass
  s: 10.0                 # [m]
  speed: 26.0             # [m/s]
  d: 1.75                 # [m]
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
