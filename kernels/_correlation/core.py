"""Taichi building blocks shared by the correlation kernels (:mod:`.fft`, :mod:`.denominators`,
:mod:`.direct`, :mod:`.spectral`, :mod:`.stats`): lane width, array types, frame layout, work split.
"""

import numpy as np
import taichi as ti

from .._backend import current_arch

#: Lanes of the CPU correlation kernels: sequences an FFT work item transforms at once (in cache),
#: columns a vector of the denominators and statistics holds, rows of a row group of the spectrum,
#: and the multiple of columns the FFT path splits a plane at. Other archs use one lane.
LANES = 8

# Why short work items: Mesa lavapipe (a software Vulkan) silently stops a shader invocation after
# ~65k loop iterations (its loop limit), so on non-CPU archs every work item is kept far below that
# (one sequence per FFT item, short chunks for the window sums).
MAX_ITEM_ITERATIONS = 40000

arr1f = ti.types.ndarray(dtype=ti.f32, ndim=1)
arr2f = ti.types.ndarray(dtype=ti.f32, ndim=2)
arr3f = ti.types.ndarray(dtype=ti.f32, ndim=3)
arr2d = ti.types.ndarray(dtype=ti.f64, ndim=2)
arr3d = ti.types.ndarray(dtype=ti.f64, ndim=3)

ELEM = {"|u1": ti.u8, "<u2": ti.u16, "<f4": ti.f32}  # frame dtypes (numpy .str) of the CPU vector kernels


ALIGN = 64  # bytes: arrays the CPU kernels read as vectors start on this boundary


def aligned_zeros(shape, dtype):
    """``np.zeros(shape, dtype)`` whose data starts on an ``ALIGN``-byte boundary."""
    dtype = np.dtype(dtype)
    n = int(np.prod(shape)) * dtype.itemsize
    raw = np.zeros(n + ALIGN, np.uint8)
    off = (-raw.ctypes.data) % ALIGN
    return raw[off:off + n].view(dtype).reshape(shape)


def planes_arg(elem):
    """Frames as the CPU kernels read them: ``(P, H, Wp / 8)`` 8-column vectors (see ``TemplateMatcher._planes``)."""
    return ti.types.ndarray(dtype=ti.types.vector(LANES, ELEM[elem]), ndim=3)



def vec_arr(ndim):
    """An ndarray argument of ``LANES``-vectors of float32 with ``ndim`` dimensions."""
    return ti.types.ndarray(dtype=ti.types.vector(LANES, ti.f32), ndim=ndim)


def worker_count(items):
    """How many workers (scratch slots) a kernel over ``items`` work items uses on this arch."""
    if current_arch() == "cpu":
        return max(1, min(items, 64))
    return max(1, items)
