"""Grasp candidates: antipodal contact pairs on an object's surface, collision-checked against
the Panda hand and the table, ranked by the demonstrated grasp."""

from retarget.grasps.candidates import GraspCandidate, GraspConfig, grasp_candidates
from retarget.grasps.mesh import ObjectGeometry, object_geometry

__all__ = ["GraspCandidate", "GraspConfig", "ObjectGeometry", "grasp_candidates", "object_geometry"]
