# Coordinator configuration (retarget.coordinator.config.CoordinatorConfig).
# Metres, seconds, radians unless a name says otherwise. Unknown keys are errors.
format_version: 1
motion:
  pregrasp_m: 0.08        # planned routes stop this far back along the approach axis
  lift_m: 0.06            # straight lift after the gripper closes
  preplace_m: 0.05        # transport stops this far above the place pose
  place_drop_m: 0.004     # the gripper opens with the object this far above its support
  retreat_m: 0.08         # straight retreat after the gripper opens
  close_s: 0.8
  open_s: 0.5
  settle_s: 0.3           # hold the last target after each move
  straight_speed_mps: 0.1
  velocity_scale: 0.5     # plans are re-timed knot by knot within these fractions of the
  acceleration_scale: 0.5 # Panda's joint velocity and acceleration limits
  wrist_turns: true       # take a hold half a turn about the approach if the arm travels less
checks:
  reach_position_m: 0.012 # TCP vs the grasp pose after the approach
  disturb_m: 0.015        # how far the approach may nudge the grasp object
  neighbour_moved_m: 0.02 # other objects stay within this of where they were
  lift_ratio: 0.6         # the object rises by at least this fraction of the lift
  follow_position_m: 0.06 # demonstrated object path vs the executed one
  follow_tilt_rad: 0.35   # peak tilt of the demonstration vs the execution (pouring)
  preplace_position_m: 0.025
  success_wait_s: 2.0     # wait this long after the retreat for the task's success
retries:
  grasp_candidates: 10    # ranked grasp candidates, tried in order
  goal_only_candidates: 2 # then the best ones again without the demonstrated path
  pause_raise_m: [0.03, 0.06]  # looser tracking: a demonstrated pause (a pour) raised,
  pause_untilt_deg: [15.0]     # then tilted less about the object's top (its spout)
  place_yaw_offsets_deg: [30.0, -30.0, 60.0, -60.0, 90.0, -90.0]  # looser: other headings
  max_attempts: 60        # planned-and-executed attempts over the whole demonstration
