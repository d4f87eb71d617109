# A scene without a robot block: `demobridge retarget --scene ... --place-robot auto` puts the
# Panda's base on the table edge that best reaches the demonstrated paths (without
# --place-robot auto the base is at the default, the world origin). Two graspable objects.
format_version: 1
name: two_objects_no_robot
table: {size_xy_m: [1.2, 0.9], height_m: 0.0, center_xy_m: [0.45, 0.0]}
objects:
  - name: mug
    shape: {type: cylinder, size: [0.035, 0.045], pose: {position: [0.0, 0.0, 0.045]}}
    pose: {position: [0.45, -0.2, 0.0]}
    mass_kg: 0.3
    rgba: [0.85, 0.3, 0.25, 1.0]
  - name: cup
    shape: {type: cylinder, size: [0.03, 0.04], pose: {position: [0.0, 0.0, 0.04]}}
    pose: {position: [0.55, 0.2, 0.0]}
    mass_kg: 0.2
    rgba: [0.95, 0.8, 0.2, 1.0]
cameras:
  - {name: front, kind: mono, pose: {position: [1.45, 0.0, 0.85], lookat: [0.45, 0.0, 0.05]},
     fovy_deg: 55, width: 224, height: 224}
  - {name: stereo, kind: stereo, baseline_m: 0.12,
     pose: {position: [0.55, -0.95, 0.6], lookat: [0.45, 0.0, 0.05]}}
