"""The DemoBridge tasks: one module per task with its scene, randomisation and success predicate."""
