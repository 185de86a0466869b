"""Same-signature NumPy/SciPy/OpenCV twins of every public kernel.

The Taichi kernels in :mod:`vibrotrack.kernels` are tested against these. Each family's twins live
in its private subpackage (``_vibration``, ``_correlation``, ``_acoustic``, module ``reference``);
this module gathers them.
"""

from ._acoustic.reference import *  # noqa: F401,F403  (Beamformer, beamform, power_to_db, STEER_TYPES, WINDOWS)
from ._correlation.reference import *  # noqa: F401,F403  (match_template, surface_stats, TemplateMatcher, SurfaceStats)
from ._vibration.reference import *  # noqa: F401,F403  (sosfilt_frames, move_*, VibrationFeature, reduce_mask, ...)
# the state of the twins' moving windows also under the short name bench/README.md's variant example uses
from ._vibration.reference import StreamWindowState as WindowState  # noqa: F401
