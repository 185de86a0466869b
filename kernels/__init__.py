"""vibrotrack.kernels: Taichi kernels behind thin NumPy wrappers.

Compute only: no file I/O, no plotting, no global state beyond the backend. Importing this package
does not import or initialise Taichi; the first kernel call initialises it lazily from
``VIBROTRACK_ARCH`` (default ``cpu``) unless :func:`init` was called first.

Every public kernel has a same-signature twin in :mod:`vibrotrack.kernels.reference`. One private
subpackage per family (``_vibration``, ``_correlation``, ``_acoustic``), each with a ``contract``
module (checks, result types, warm-up rules) that its Taichi kernels and its ``reference`` twins
import; the two sides never import each other.
"""

from importlib import import_module

from ._backend import (  # noqa: F401
    ARCHS,
    BackendError,
    auto_reason,
    current_arch,
    ensure_init,
    init,
    is_initialized,
    probe_archs,
    sync,
    vulkan_is_software,
)

# Public names defined in submodules, loaded on first access (PEP 562) so that importing
# vibrotrack.kernels stays cheap and never touches Taichi. name -> submodule.
_LAZY = {
    # vibration feature (docs/method.md §1): IIR, moving windows, fused feature
    "sosfilt_frames": "._vibration.iir",
    "sosfilt_frames_zi": "._vibration.iir",
    "settling_frames": "._vibration.contract",
    "warmup_frames": "._vibration.contract",
    "move_max": "._vibration.window",
    "move_min": "._vibration.window",
    "move_range": "._vibration.window",
    "move_mean": "._vibration.window",
    "StreamWindowState": "._vibration.window",
    "VibrationFeature": "._vibration.feature",
    "FeatureResult": "._vibration.contract",
    # correlation surfaces (docs/method.md §2.1-2.2)
    "match_template": "._correlation.matcher",
    "surface_stats": "._correlation.stats",
    "TemplateMatcher": "._correlation.matcher",
    "SurfaceStats": "._correlation.contract",
    # acoustic images (docs/method.md §3)
    "beamform": "._acoustic.beamform",
    "Beamformer": "._acoustic.beamform",
    "power_to_db": "._acoustic.contract",
    # reference twins, as a submodule
    "reference": ".reference",
}

__all__ = sorted(["init", "ensure_init", "current_arch", "is_initialized", "probe_archs", "sync",
                  "auto_reason", "vulkan_is_software", "BackendError", "ARCHS", *_LAZY])


def __getattr__(name):
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module 'vibrotrack.kernels' has no attribute {name!r}")
    m = import_module(mod, __name__)
    value = m if name == "reference" else getattr(m, name)
    globals()[name] = value
    return value


def __dir__():
    return __all__
