format_version: 1
name: regression
cameras:
  - {name: cam, pose: {position: [1, 0, 1], lookat: [1.0e+200, 0, 0]}, width: 64, height: 48}
