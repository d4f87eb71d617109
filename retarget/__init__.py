"""The retargeting solver: collision model, seat IK, global routing, trajectory optimisation."""
