"""Small synthetic scenes shared by tests of several packages (imported as ``scenes``, like
``tolerances``: ``tests/`` is on ``sys.path`` through ``tests/conftest.py``)."""

import numpy as np


def drifting_flicker(T=100, H=24, W=32, fps=1000.0, f=100.0):
    """``(T, H, W)`` uint8: a 6x6 patch whose brightness is an ``f`` Hz square wave at ``fps``, drifting
    right 1 px every 10 frames from x = 8 (rows 9..14) on a flat background of 50."""
    t = np.arange(T) / fps
    frames = np.full((T, H, W), 50, np.uint8)
    on = np.sin(2 * np.pi * f * t) >= 0
    for i in range(T):
        x = 8 + i // 10
        frames[i, 9:15, x:x + 6] = 170 if on[i] else 80
    return frames
