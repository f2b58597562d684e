# The safety family with TVs that ignore the EV (issue 6): like 'safety', but a TV starts
# its lane change at its drawn time whatever is beside or behind it in the target lane,
# and never brakes for the vehicle ahead. This breaks the safe set's assumption that the
# vehicles behind and beside the EV do not drive into it (thesis 3.3): the collisions it
# lets through are the TV's doing, and the campaign reports them as such.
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
  responsible: false
