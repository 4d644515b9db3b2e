"""reference_builder.pose6d: category-level object 6-DoF estimation from one HOI image per milestone.

The paper's section 4.3: a view selector and semantic correspondences give coarse poses (SIFT by
default, DINOv2 from a local checkpoint), a texture-free render-and-compare search covers templates
whose look differs from the image, and a soft differentiable rasteriser refines the best hypotheses
under silhouette, relative-depth, human-depth, hand-contact and penetration losses.
"""

from reference_builder.pose6d.config import ObjectFit, ObjectObservation, Pose6DConfig
from reference_builder.pose6d.estimator import fit_object_poses

__all__ = ["ObjectFit", "ObjectObservation", "Pose6DConfig", "fit_object_poses"]
