# An OBJ mesh object: a soup can (YCB-like: 6.6 cm across, 10.2 cm tall), with its own mesh as
# the collision mesh (convex, so no decomposition), next to a primitive bowl-like target.
# Retarget a demo in it with: demobridge retarget --scene assets/scenes/soup_can.yaml --demo ...
format_version: 1
name: soup_can
table: {size_xy_m: [1.2, 0.9], height_m: 0.0, center_xy_m: [0.45, 0.0]}
robot:
  base: {position: [0.0, 0.0, 0.0], quat_wxyz: [1.0, 0.0, 0.0, 0.0]}
  q_init: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
objects:
  - name: soup_can
    parts:
      - {type: mesh, mesh: meshes/soup_can.obj, scale: 1.0,
         pose: {position: [0.0, 0.0, 0.051]}, rgba: [0.75, 0.15, 0.1, 1.0]}
    pose: {position: [0.5, -0.15, 0.0]}
    mass_kg: 0.35
    friction: 1.0
    graspable: true
  - name: tray
    shape: {type: box, size: [0.08, 0.08, 0.005], pose: {position: [0.0, 0.0, 0.005]}}
    pose: {position: [0.5, 0.18, 0.0]}
    graspable: false
    rgba: [0.3, 0.45, 0.7, 1.0]
cameras:
  - {name: front, kind: mono, pose: {position: [1.45, 0.0, 0.85], lookat: [0.45, 0.0, 0.05]},
     fovy_deg: 55, width: 224, height: 224}
