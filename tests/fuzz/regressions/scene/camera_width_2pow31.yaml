format_version: 1
name: regression
cameras:
  - {name: cam, pose: {position: [1, 0, 1], quat_wxyz: [1, 0, 0, 0]}, width: 2147483648, height: 224}
