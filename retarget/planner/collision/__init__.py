"""The planner's collision model: robot spheres, a fixed-size world pool, signed distances."""
