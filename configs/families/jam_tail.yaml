# The tail of a jam (issue 13). A stopped or slow queue (0-10 m/s) in the EV's lane whose
# last car starts 95-150 m ahead, at or beyond the 100 m detection range, while the EV
# drives 25-35 m/s; queues in a lane beside and in any lane may stand there too. The
# start check redraws a start from which even full braking is too late (counted). Both EV
# models, straight and curved roads (|K| up to 0.004 1/m), 2-4 lanes.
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
  ego: {s: 60.0, speed: [25.0, 35.0]}
  observation: {max_tvs: 16}
  traffic: null
  queues:
    - {lane: ego, count: [2, 6], s_ahead: [95.0, 150.0], speed: [0.0, 10.0]}
    - {lane: beside_ego, count: [0, 5], s_ahead: [95.0, 170.0], speed: [0.0, 10.0]}
    - {lane: any, count: [0, 4], s_ahead: [100.0, 200.0], speed: [0.0, 10.0]}
