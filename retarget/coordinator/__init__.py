"""The sim-in-the-loop coordinator: a demonstration in, a validated rollout and a report out."""
