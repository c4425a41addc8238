"""The names and limits the command line offers, in a module that imports nothing.

``jaxgrasp --help`` builds its parser from these without starting NumPy, JAX or OpenCV
(issue 26: start-up); the library's modules take them from here, so each has one
definition: ``boundary`` (buckets, the normal window), ``ga.config`` (objectives, slide
tolerances), ``certified`` (solvers), ``vision.subpixel`` (boundary models).
"""
from __future__ import annotations

__all__ = ["AUTO_MAX_POINTS", "BOUNDARY_MODELS", "BUCKET_MULTIPLE", "DEFAULT_SLIDE_TOLERANCE_PX", "DEFAULT_WINDOW",
           "FRICTION_AUTO_MAX_POINTS", "MAX_BUCKET", "MAX_EXHAUSTIVE_BUCKET", "MAX_SLIDE_TOLERANCE_MM", "OBJECTIVES",
           "SOLVERS"]

#: Boundaries are padded to a multiple of this many points (a bucket: one compiled program each).
BUCKET_MULTIPLE = 64
#: The largest bucket allowed by default (points per boundary).
MAX_BUCKET = 4096
#: Default normal smoothing window k (measured on pixel boundaries: docs/performance.md,
#: "Normals").
DEFAULT_WINDOW = 3
#: What the GA maximises: the paper's objective (eq. 2) or Ferrari-Canny's epsilon.
OBJECTIVES = ("paper", "epsilon")
#: The camera pipeline's slide tolerance, pixels: the position error is the camera's, a
#: fraction of a pixel whatever the mm scale (``GAConfig.slide_at_scale``). At 1 mm a pixel
#: it is ``problem.DEFAULT_SLIDE_TOLERANCE_MM``.
DEFAULT_SLIDE_TOLERANCE_PX = 0.5
#: The largest slide tolerance: how far along the boundary a point's ``turn_rate`` looks
#: (``boundary.TURN_REACH_MM``, which a test checks this equals).
MAX_SLIDE_TOLERANCE_MM = 1.0
#: The solvers a grasp can be planned with.
SOLVERS = ("ga", "exact", "auto")
#: ``auto`` proves frames whose bucket holds at most this many points (a proof's time grows
#: about as N^4 / tile^4 boxes: docs/performance.md, "Exhaustive"), and runs the GA beyond.
AUTO_MAX_POINTS = 320
#: The largest bucket a four-finger proof takes, frictionless (``exact.exhaustive``: its
#: triple cache is ~330 MB at tile 16) or with friction (``friction_optimum``: a box of
#: tiles of bucket / 64 points holds tile^4 quadruples).
MAX_EXHAUSTIVE_BUCKET = 1024
#: ``auto`` with friction, by the number of fingers: a two-finger proof takes 1-2 ms up to
#: 1000 points, every bucket is proved; a three-finger proof grows as the triples (16 ms at
#: 256 points, 240 ms at 510), the four-finger limit holds; four fingers are proved up to 320
#: points for the certificate: a four-finger proof takes 0.1-0.4 s at 128-256 points, and
#: since the GA's completion by ``lax.map`` the GA is about 3x faster there (72 against
#: 229 ms median; docs/performance.md, "Four fingers with friction", "The frictional GA at
#: the proof").
FRICTION_AUTO_MAX_POINTS = {2: MAX_BUCKET, 3: AUTO_MAX_POINTS, 4: AUTO_MAX_POINTS}
#: How ``vision`` turns a traced contour into a Boundary: ``subpixel`` (the threshold
#: crossing of the grey image, a smooth curve and its normals: the default) or ``pixels``
#: (the contour's pixel centres with window-k normals: the paper's pipeline).
BOUNDARY_MODELS = ("subpixel", "pixels")
