"""MimicGen-style augmentation: one demonstration, many variants with the objects moved.

``make_variants(task_or_scene, demo, AugmentOptions(...))`` draws new object poses in the
reachable part of the table, moves the demonstration with them segment by segment (relative
to the object each segment is about) and returns ``Variant``s; ``measure`` retargets them.
"""

from retarget.augment.options import AugmentError, AugmentOptions, PlacementError
from retarget.augment.variants import Augmenter, Variant, make_variants

__all__ = [
    "AugmentError",
    "AugmentOptions",
    "Augmenter",
    "PlacementError",
    "Variant",
    "make_variants",
]
