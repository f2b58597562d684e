# Everything at once (issue 13): random traffic (also behind the EV, lane changes both
# ways) plus scripted events of every kind: a cut-in that then slows down, a queue in the
# EV's lane whose lead brakes (to a stop or a lower speed) and speeds up again, a car
# standing still 150-300 m ahead in any lane (beyond the detection range at the start),
# and a faster TV from behind that changes lane and comes back. Both EV models, straight
# and curved roads (|K| up to 0.004 1/m), 2-4 lanes.
base: random_two_lane
duration: 20.0             # [s]
lanes: [2, 4]
curved_fraction: 0.5
curvature: [0.001, 0.004]  # |K| [1/m]
turn: both
curve_start: [50.0, 200.0] # [m]
ego_models: [point_mass, bicycle]
tv_behaviours: [responsible, non_reactive]
scenario:
  start_check: true
  ego: {s: 100.0, speed: [24.0, 32.0]}
  observation: {max_tvs: 12}
  traffic:
    count: [2, 5]
    s_ahead: [-80.0, 250.0]
    speed: [20.0, 30.0]
    p_lc: [0.0, 0.5]
    maneuver_start: [0.0, 15.0]
    min_gap: 12.0
    lc_direction: random
    reject_meeting: false
  tvs:
    - lane: beside_ego     # a cut-in that then slows down
      s_ahead: [20.0, 100.0]
      speed: [16.0, 26.0]
      p_lc: [0.0, 1.0]
      lc_direction: {choice: [ego, auto]}
      maneuver: lk
      events:
        - {kind: lane_change, to: ego, within: [5.0, 40.0]}
        - {kind: speed, speed: [10.0, 25.0], after: [1.0, 6.0]}
    - lane: any            # standing still, beyond the detection range at the start
      s_ahead: [150.0, 300.0]
      speed: 0.0
      maneuver: lk
    - lane: any            # faster, from behind, changes lane and comes back
      s_ahead: [-60.0, -20.0]
      speed: [30.0, 36.0]
      maneuver: lk
      events:
        - {kind: lane_change, to: {choice: [left, right]}, at: [1.0, 8.0]}
        - {kind: lane_change, to: start, after: [3.0, 8.0]}
  queues:
    - lane: ego
      count: [1, 3]
      s_ahead: [40.0, 120.0]
      speed: [18.0, 27.0]
      lead_events:
        - {kind: brake, speed: {choice: [0.0, [5.0, 15.0]]}, at: [2.0, 14.0]}
        - {kind: speed, speed: [15.0, 27.0], after: [2.0, 6.0]}
