format_version: 1
name: regression
objects:
  - {name: thing, shape: {type: mesh, mesh: "a\0b.obj"}, pose: {position: [0.5, 0, 0.05]}, mass_kg: 0.1}
