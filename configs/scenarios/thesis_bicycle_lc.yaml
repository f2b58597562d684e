# Thesis 4.1.2, Table 4.2: kinematic bicycle EV (eq. 2.5) on a straight two-lane road.
# EV and TV both start on the right lane with the left lane as their target. Table
# 4.2(b) repeats Table 4.1(b); the text says the TV changes lane with probability 1.0,
# which is what we follow.
name: thesis_bicycle_lc
duration: 30.0            # [s] the EV re-overtakes on the left by ~18 s
traffic: null
tv_model: {lane_changes: announced}  # the TVs follow their announced maneuvers (thesis Assumption 5)
observation: {beyond_range: free}   # nothing beyond the detection range: every TV is scripted (and seen)
ego:
  model: bicycle
  s: 10.0                 # x [m]
  speed: 26.0             # v [m/s]
  d: 1.75                 # y [m]
  heading: 0.0            # psi [rad]
  reference_lane: 1       # l_ref = 5.25 m (left lane)
  reference_speed: 30.0   # [m/s]
tvs:
  - s: 40.0               # x [m]
    speed: 27.0           # v_x [m/s]
    d: 1.75               # y [m]
    lateral_speed: 0.0    # v_y [m/s]
    p_lk: 0.0
    p_lc: 1.0
    maneuver: lc
    maneuver_start: 0.0   # [s] changes lane from the start
    lc_direction: left
