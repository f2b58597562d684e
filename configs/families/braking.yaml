# Braking ahead (issue 13). A lead TV in the EV's lane, or the head of a queue of up to
# four, brakes at its bound (the TV model's -3 m/s^2) to a lower speed (5-18 m/s) or to a
# stop, at a random time; the followers of a queue brake after it (IDM). A second queue in
# a lane beside may brake too. Random traffic around. Both EV models, straight and curved
# roads (|K| up to 0.004 1/m), 2-4 lanes.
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
  ego: {s: 60.0, speed: [24.0, 30.0]}
  observation: {max_tvs: 12}
  traffic:
    count: [0, 3]
    s_ahead: [-60.0, 250.0]
    speed: [22.0, 30.0]
    p_lc: [0.0, 0.3]
    min_gap: 15.0
    lc_direction: random
    reject_meeting: false
  queues:
    - lane: ego            # the lead (count 1) or a queue
      count: [1, 4]
      s_ahead: [20.0, 80.0] # its last TV's centre ahead of the EV's [m]
      speed: [18.0, 28.0]
      p_lc: [0.0, 0.3]
      lead_events:
        - {kind: brake, speed: {choice: [0.0, [5.0, 18.0]]}, at: [1.0, 12.0]}   # decel: the bound
    - lane: beside_ego
      count: [0, 3]
      s_ahead: [10.0, 120.0]
      speed: [18.0, 28.0]
      lead_events:
        - {kind: brake, speed: {choice: [0.0, [5.0, 18.0]]}, at: [1.0, 15.0]}
