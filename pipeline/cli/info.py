"""``vibrotrack info``: versions, the arch in use and which archs initialise here."""

from __future__ import annotations

import json
import platform


def register(sub):
    p = sub.add_parser("info", help="versions, the arch in use, and which Taichi archs initialise here")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.add_argument("--no-probe", action="store_true", help="skip trying each arch (each try takes a few seconds)")
    p.set_defaults(func=run)


def collect(probe=True):
    """Information about this installation, as a dict."""
    import os

    import numpy
    import scipy

    from vibrotrack import kernels
    from vibrotrack.pipeline.cli import _version

    try:
        import cv2

        cv = cv2.__version__
    except ImportError:  # pragma: no cover
        cv = None
    from importlib.metadata import version

    info = {
        "vibrotrack": _version(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "taichi": version("taichi"),
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "opencv": cv,
        "arch_requested": os.environ.get("VIBROTRACK_ARCH") or "cpu (default)",
        "arch_in_use": kernels.current_arch(),
        "vulkan_is_software": kernels.vulkan_is_software(),
    }
    if probe:
        info["archs_available"] = kernels.probe_archs()
    return info


def run(args):
    info = collect(probe=not args.no_probe)
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    for k, v in info.items():
        if k == "archs_available":
            v = ", ".join(f"{a}: {'yes' if ok else 'no'}" for a, ok in v.items())
        print(f"{k:>20}: {v}")
    return 0
