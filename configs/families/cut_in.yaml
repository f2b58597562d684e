# Cut-ins (issue 13). A TV in a lane beside the EV's changes into the EV's lane once its
# bumper is 5-40 m ahead of the EV's, within the TV model's bounds (a lane change takes
# 5-8 s at 0.25 m/s^2). Non-reactive TVs (the thesis' TV model) do so whatever the EV
# does; responsible ones wait for MOBIL's gap check. The EV is told p_LC anywhere in
# [0, 1], with the LC pointing at its lane or, mis-told, the other way. A second TV
# changes in and, 2-6 s later, back out. Light random traffic elsewhere. Both EV models,
# straight and curved roads (|K| up to 0.004 1/m), 2-4 lanes.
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
  start_check: true        # redraw a start without a safe fallback (counted)
  ego: {s: 60.0, speed: [24.0, 30.0]}   # [m], [m/s]
  observation: {max_tvs: 10}
  traffic:                 # background TVs in any lane
    count: [0, 3]
    s_ahead: [40.0, 250.0] # [m]
    speed: [20.0, 28.0]    # [m/s]
    p_lc: [0.0, 0.3]
    min_gap: 15.0          # [m]
    lc_direction: random
    reject_meeting: false  # the TVs follow and give way to each other
  tvs:
    - lane: beside_ego     # the cut-in
      s_ahead: [15.0, 90.0]
      speed: [14.0, 26.0]  # slower than the EV, which closes in
      p_lc: [0.0, 1.0]
      lc_direction: {choice: [ego, auto]}   # told toward the EV's lane, or mis-told
      maneuver: lk         # its lane change is the event
      events:
        - {kind: lane_change, to: ego, within: [5.0, 40.0]}
    - lane: beside_ego     # in and back out
      s_ahead: [60.0, 160.0]
      speed: [14.0, 24.0]
      p_lc: [0.0, 1.0]
      lc_direction: ego
      maneuver: lk
      events:
        - {kind: lane_change, to: ego, within: [5.0, 40.0]}
        - {kind: lane_change, to: start, after: [2.0, 6.0]}
