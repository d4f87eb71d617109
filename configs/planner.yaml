# MotionPlanner configuration (retarget.planner.config.PlannerConfig). Lengths in metres, times in seconds.
format_version: 1
knots: 64                 # T, knots of the optimised joint trajectory
taper_knots: 12           # tau, final knots over which the grasp object's clearance tapers
clearance_m: 0.01         # delta, clearance kept from obstacles and the floor
grasp_clearance_m: 0.0    # the tapered clearance at the last knot, taper target only: contact, never penetration
table_standoff_m: 0.01    # robot spheres stay this far above the table top
self_clearance_m: 0.0     # between spheres of non-adjacent links
active_pairs_per_knot: 24 # collision rows per knot in the QP (fixed sparsity)
activation_margin_m: 0.05 # pairs farther apart than clearance + margin are inactive
weights:
  track_position: 20.0    # per-knot reference tracking (with a reference)
  track_orientation: 2.0
  terminal_position: 5000.0
  terminal_orientation: 200.0
  velocity: 1.0
  acceleration: 10.0
  posture: 0.001
  slack: 1000.0           # exact-penalty weight on collision slack
sqp:
  max_iterations: 40
  trust_region_rad: 0.3
  min_trust_region_rad: 0.002
  step_tolerance_rad: 0.0005
  cost_tolerance: 0.0001
  goal_only_cost_tolerance: 0.01  # no reference path: only smoothness to gain, stop sooner
  violation_tolerance_m: 0.0005
seat_ik:
  random_seeds: 10
  max_iterations: 60
  position_tolerance_m: 0.001
  orientation_tolerance_rad: 0.01
route:
  max_checks: 200000      # configuration checks per RRT-Connect call: the budget (deterministic)
  time_budget_s: 10.0     # outer wall-clock cap only
  validity_margin_m: 0.005
  motion_resolution_m: 0.002 # gaps between checked samples with less travel pass uncertified (routes and plans)
  simplify: true
timing:
  velocity_scale: 0.4     # fraction of the Panda's velocity limits used when time-parameterising
  acceleration_scale: 0.4
