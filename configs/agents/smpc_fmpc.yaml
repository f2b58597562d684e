# The SMPC guarded by the FMPC (thesis Fig. 3.16). Values override agents/settings.py.
horizon_smpc: 12          # N_SMPC [-]
horizon_fmpc: 12          # N_FMPC [-]
smpc:                     # SMPC cost weights (eq. 2.14a)
  speed: 1.0              # (v - v_ref)^2 [(m/s)^-2]
  lateral: 0.6            # (d - d_ref)^2 [m^-2]
  lateral_rate: 1.0       # v_d^2 or (100 phi)^2
  accel: 0.5              # a^2 [(m/s^2)^-2]
  lateral_input: 4.0      # (a_d / a_d_max)^2 or (delta / delta_max)^2
  terminal: 5.0           # S = terminal * Q
fmpc:                     # FMPC cost weights (eq. 2.15a)
  speed: 0.5
  lateral: 0.6
  lateral_rate: 1.0
  accel: 0.5
  lateral_input: 4.0
  terminal: 2.0
regions:
  rear_margin: 4.0        # region's rear column behind the EV's planned rear [m]
  front_margin: 2.0       # front column one step of travel plus this ahead [m]
solver:
  eps_abs: 1.0e-5
  eps_rel: 1.0e-5
  max_iter: 4000
  polish: true
  constraint_tolerance: 1.0e-3   # [m], [m/s]
  sqp_iterations: 3
terminal_brake: null      # terminal control law's largest deceleration [m/s^2]; null: the EV's own (ego.accel[0])
# Additions to the thesis (agents/planner.py docstring); the guarantee is unchanged:
acceptance_margin: 2.0    # the FMPC certifying u_SMPC(0) ends this far inside the terminal set [m]
replan_failsafe: true     # a refused step re-plans the failsafe by an FMPC from x_0
shield_search: 0          # shield:<agent>: bisections toward a refused proposal for the nearest certified input (0: the failsafe's as is; opt-in, see PlannerSettings)
smpc_rear_bound: false    # the SMPC's last state can still stop behind the TVs ahead (stock traffic: true)
keep_lane_retry: false    # an infeasible lane change waits: the SMPC re-solved in the EV's lane (stock: true)
