"""reference_builder: a text prompt to a TaskBundle (the source paper's section 4, offline).

One module per stage, each behind a small backend protocol: ``prompt`` (parsing), ``contacts``
(contact labels), ``templates`` (object templates), ``motion_prior`` (text-to-motion primitives and
motion-file importers), ``milestones2d`` (2D HOI milestones), ``pose_uplift`` (2D keypoints to the
skeleton), ``interpolate`` (milestones to a dense 30 fps reference) and ``pipeline`` (the whole
build and the bundle export). Submodules import their heavy dependencies (torch, OpenCV) lazily.
"""
