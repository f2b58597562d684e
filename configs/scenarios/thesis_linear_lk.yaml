# Thesis 4.1.1, Table 4.1: linear point-mass EV (eq. 2.1) on a straight two-lane road,
# one TV ahead that keeps its lane with probability 1.0.
name: thesis_linear_lk
duration: 30.0            # [s] the EV passes the TV and returns to the right lane by ~22 s
traffic: null             # fixed TVs below, no random traffic
tv_model: {lane_changes: announced}  # the TVs follow their announced maneuvers (thesis Assumption 5)
observation: {beyond_range: free}   # nothing beyond the detection range: every TV is scripted (and seen)
ego:
  model: point_mass
  s: 10.0                 # x [m]
  speed: 26.0             # v_x [m/s]
  d: 1.75                 # y [m], right lane centre
  lateral_speed: 0.0      # v_y [m/s]
  reference_lane: 0       # l_ref = 1.75 m (right lane)
  reference_speed: 30.0   # [m/s]
tvs:
  - s: 40.0               # x [m]
    speed: 27.0           # v_x [m/s]
    d: 1.75               # y [m]
    lateral_speed: 0.0    # v_y [m/s]
    p_lk: 1.0
    p_lc: 0.0
    maneuver: lk
