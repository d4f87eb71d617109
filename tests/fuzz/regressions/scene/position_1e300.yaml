format_version: 1
name: regression
objects:
  - {name: thing, shape: {type: sphere, size: [0.03]}, pose: {position: [1.0e+300, 0, 0.05]}, mass_kg: 0.1}
