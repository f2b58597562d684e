# Thesis 4.1.3, Table 4.3: road-aligned bicycle EV (eq. 2.7) on a two-lane road that is
# straight for 200 m and then curves with K = 0.002 1/m. Two TVs with LK 0.8 / LC 0.2;
# their actual dynamics follow the most probable maneuver (LK).
name: thesis_curved_two_tv
duration: 40.0            # [s] the EV passes TV2 (80 m ahead at 27 m/s) with margin
traffic: null
tv_model: {lane_changes: announced}  # the TVs follow their announced maneuvers (thesis Assumption 5)
observation: {beyond_range: free}   # nothing beyond the detection range: every TV is scripted (and seen)
road:
  lanes: 2
  lane_width: 3.5         # [m]
  length: 1500.0          # [m] along the right edge
  curve_start: 200.0      # [m]
  curvature: 0.002        # [1/m], turning left
ego:
  model: bicycle
  s: 10.0                 # s [m]
  speed: 26.0             # v [m/s]
  d: 1.75                 # d [m]
  heading: 0.0            # phi [rad]
  reference_lane: 0       # l_ref = 1.75 m
  reference_speed: 30.0   # [m/s]
tvs:
  - s: 40.0               # TV1, right lane
    speed: 27.0
    d: 1.75
    p_lk: 0.8
    p_lc: 0.2
    maneuver: most_likely
  - s: 90.0               # TV2, left lane
    speed: 27.0
    d: 5.25
    p_lk: 0.8
    p_lc: 0.2
    maneuver: most_likely
render:                   # the curve turns up the screen: a taller frame keeps the TVs in view
  screen_width: 900       # [px]
  screen_height: 480      # [px]
  scaling: 3.5            # [px/m]
  centering: [0.25, 0.7]  # EV at 25 % from the left, 70 % from the top
