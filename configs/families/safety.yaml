# The safety campaign's scenario family (issue 6): every episode seed draws 2-4 lanes, a
# straight road or one curving left or right with |K| in [0.001, 0.004] 1/m, the EV model
# and lane, 1-6 TVs with told LC probabilities in [0, 0.5] whose actual maneuver is drawn
# from them (so TVs sometimes take their low-probability maneuver). TV behaviour stays
# inside the modelled bounds (the env's TV model is the planner's), and the TVs are
# responsible road users, as the failsafe's safe set assumes of the vehicles behind and
# beside the EV: IDM car following and MOBIL's gap check before a lane change, braking
# within the model's bounds (gridmpc_env/tv_rules.py). 'safety_unruly' drops that.
base: random_two_lane
duration: 20.0            # [s]
lanes: [2, 4]
curved_fraction: 0.5
curvature: [0.001, 0.004] # |K| [1/m]
turn: both
curve_start: [50.0, 200.0] # [m]
ego_models: [point_mass, bicycle]
tvs: [1, 6]
p_lc: [0.0, 0.5]
s_ahead: [25.0, 150.0]    # [m]
tv_behaviour:
  responsible: true
