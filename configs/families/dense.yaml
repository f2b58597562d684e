# Dense traffic (issue 13): 3-4 lanes, 6-12 TVs that follow and give way to each other
# (IDM / MOBIL among the TVs), a queue, TVs behind the EV and faster than it (random
# traffic from 100 m behind, and a TV 25-70 m behind at 31-36 m/s that changes lanes),
# lane changes in both directions. Both EV models, straight and curved roads (|K| up to
# 0.004 1/m).
base: random_two_lane
duration: 20.0             # [s]
lanes: [3, 4]
curved_fraction: 0.5
curvature: [0.001, 0.004]  # |K| [1/m]
turn: both
curve_start: [50.0, 200.0] # [m]
ego_models: [point_mass, bicycle]
tv_behaviours: [responsible, non_reactive]
scenario:
  start_check: true
  ego: {s: 150.0, speed: [22.0, 30.0]}
  observation: {max_tvs: 12}
  traffic:
    count: [3, 7]
    s_ahead: [-100.0, 200.0] # behind and ahead [m]
    speed: [18.0, 32.0]
    p_lc: [0.0, 0.6]
    maneuver_start: [0.0, 15.0]
    min_gap: 8.0
    lc_direction: random   # left or right
    reject_meeting: false
  queues:
    - {lane: any, count: [2, 4], s_ahead: [20.0, 150.0], speed: [14.0, 26.0], p_lc: [0.0, 0.2]}
  tvs:
    - lane: {choice: [ego, beside_ego]}   # faster, from behind
      s_ahead: [-70.0, -25.0]
      speed: [31.0, 36.0]
      p_lc: [0.0, 0.5]
      maneuver: lk
      events:
        - {kind: lane_change, to: {choice: [left, right]}, at: [2.0, 12.0]}
