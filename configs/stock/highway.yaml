# How gridmpc drives highway-env's stock straight-road envs (highway-v0, highway-fast-v0),
# issue 7. `highway` is merged into the stock env's own config; `env` is our env config
# for the planner's view of that road (validated like a scenario; the road's lanes come
# from the stock env); `estimator` reads maneuver probabilities from what a sensor sees;
# `planner` tunes the SMPC / FMPC planner for this traffic (agents/settings.py keys; they
# override configs/agents/<agent>.yaml, and a caller's own overrides override them).
highway:
  policy_frequency: 5          # dt = 0.2 s, ours (highway-env's default is 1 Hz)
  offroad_terminal: true
  action:
    type: ContinuousAction
    longitudinal: true
    lateral: true
    clip: true
    # the physical ranges of our EV (env.ego below): a [m/s^2] and delta [rad], mapped
    # linearly from [-1, 1] as our own ActionMapper does, so actions pass through unchanged
    acceleration_range: [-8.0, 3.0]
    steering_range: [-0.05, 0.05]
    speed_range: [0.0, 40.0]   # no reversing
env:
  ego:
    model: bicycle             # highway-env's ego is this kinematic bicycle (l_r = l_f = L/2)
    length: 5.0                # highway-env Vehicle.LENGTH [m]
    width: 2.0                 # Vehicle.WIDTH [m]
    accel: [-8.0, 3.0]         # [m/s^2]: braking 0.8 g, harder than IDM traffic (6, below)
    steering: [-0.05, 0.05]    # [rad]
    speed_bounds: [0.0, 40.0]  # [m/s]
    reference_speed: 30.0      # the road's speed limit [m/s]
  # The FMPC's worst case for IDM / MOBIL traffic, from highway-env's own limits
  # (vehicle/behavior.py, vehicle/controller.py of highway-env 1.12):
  tv_model:
    accel: [-6.0, 3.0]         # IDM output clipped to +-ACC_MAX = 6; IDM never exceeds COMFORT_ACC_MAX = 3
    lateral_speed: [-6.0, 6.0] # lateral controller: v_lat = -r / TAU_LATERAL (0.6 s), heading clipped to pi/4; 5.97 m/s measured
    # The controller changes lateral speed within one step (up to 26 m/s^2 at 5 Hz). A
    # bound that covers that makes every TV in the next lane reach the EV's lane within
    # the horizon, so the EV could never drive beside or near one. This bound instead
    # says what MOBIL guarantees: a TV starts a lane change only into a gap its new
    # follower can keep braking at most 2 m/s^2 (LANE_CHANGE_MAX_BRAKING_IMPOSED), so a
    # TV that has not begun to move stays in its lane over the horizon (0.25 m/s^2 keeps
    # its body inside: 0.85 m in 2.6 s), and one that has is seen within a step, at its
    # lateral speed. `lateral_accel: [-26, 26]` gives the strict worst case.
    lateral_accel: [-0.25, 0.25]
    speed_bounds: [0.0, 30.0]  # IDM's v0 is clipped to the lane's speed limit, 30 m/s
    noise_std: [0.3, 0.05]     # the POG's spread (IDM cars are deterministic) [m/s^2]
  observation:
    max_tvs: 12
estimator:
  window: 3                    # samples of (offset, lateral speed) averaged [-]
  lookahead: 1.0               # the lateral speed projected this far ahead [s]
  deadband: 0.5                # projected offsets below this are lane keeping [m]
  prior: 0.1                   # p_LC of a TV that shows no lateral motion [-]
  max_p_lc: 0.95
planner:
  # The speed governor (on by default) makes the SMPC follow a slower TV at the distance the
  # FMPC accepts instead of closing in and being braked back by the failsafe; the SMPC's
  # rear bound on top of it only adds jerk here (6.6 against 3.3 m/s^3 in the test episode).
  smpc_rear_bound: false
  keep_lane_retry: true        # a lane change without room yet waits in the EV's lane
  lane_policy:
    # The thesis changes lanes only for a TV less than 20 m ahead, but in this traffic the
    # FMPC keeps the EV a stopping distance behind a TV that may brake at 6 m/s^2 (about
    # 35 m at 21 m/s), so that rule never fires: here the EV also leaves a lane for a
    # slower TV within 20 m + 1.5 s at its speed, into a neighbour lane at least 1 m/s faster.
    headway: 1.5               # [s]
    speed_gain: 1.0            # [m/s]
