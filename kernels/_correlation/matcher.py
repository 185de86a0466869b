"""Correlation surfaces in Taichi: OpenCV-exact zero-mean NCC (``TM_CCOEFF_NORMED``), gray and RGB.

The contract (docs/method.md §2.1-2.2) is in :mod:`.contract`; :mod:`.reference` holds the
NumPy/OpenCV twins. :class:`TemplateMatcher` keeps the template's spectrum, statistics and all work
buffers, so a tracker pays only the per-frame work, and launches:

* the denominators (:mod:`.denominators`);
* the numerator ``sum (I - mu)(R - mean_R)`` by one of two paths, ``method="auto"`` choosing by
  cost (:func:`choose_method`): ``"direct"`` (:mod:`.direct`) for small templates, ``"fft"``
  (:mod:`.spectral`) for the rest;
* on the CPU FFT path the per-row statistics from the last pass (:mod:`.stats`).

The kernels differ by arch (CPU: vector forms and, from :data:`.spectral.PIPELINE_MIN_PIXELS`, one
launch; other archs: short work items); ``TemplateMatcher`` picks them.
"""

import contextlib
import math

import cv2
import numpy as np
import taichi as ti

from .._backend import current_arch, ensure_init
from . import fft as _fft
from .contract import ZERO_VARIANCE_RTOL, MatcherBase, SurfaceStats, check_match_inputs, check_region
from .core import ALIGN, LANES, MAX_ITEM_ITERATIONS, aligned_zeros, worker_count
from .denominators import col_sums_kernel, inv_std_kernel, inv_std_kernel_x, row_sums_kernel
from .direct import direct_kernel
from .spectral import (
    FLAG_STATS,
    FLAG_TEMPLATE,
    GEOM_LEN,
    PIPELINE_FLAGS,
    PIPELINE_MIN_PIXELS,
    cols_kernel,
    cols_kernel_v,
    fft_geometry,
    fft_pipeline_kernel_v,
    rows_fwd_kernel,
    rows_fwd_kernel_v,
    rows_inv_kernel,
    rows_inv_kernel_v,
    template_kernel_v,
)
from .stats import combine_stats, surface_stats

__all__ = ["match_template", "surface_stats", "TemplateMatcher", "SurfaceStats", "choose_method"]

_MAX_PLANE_ELEMS = 1 << 23  # complex elements per launch group (bounds work-buffer memory)
# On CPU (FFT path) a launch group is kept near the caches instead: a batch of 8 RGB 640x480 frames
# (24 planes of 512 x 384) ran at 7.8 ms a frame in one launch, 6.1 in launches of one frame
_CPU_PLANE_ELEMS = 4 * 512 * 384
#: Participants of the one-launch kernel; None: one per CPU thread (tests set more).
_PIPELINE_WORKERS = None


def choose_method(image_hw, template_hw):
    """``"direct"`` or ``"fft"``: which numerator path ``method="auto"`` takes for these sizes.

    A cost model in multiply-adds per plane: the direct path does ``oh * ow * h * w``; the FFT path
    ~``c * N0 * N1 * log2(N0 * N1)`` for its four passes of 1-D transforms (``c`` measured on this
    machine: 10 on the CPU backend, 100 on other archs, whose FFT items run serially per thread).
    """
    (H, W), (h, w) = image_hw, template_hw
    g = fft_geometry(H, W, h, w)
    direct = g["oh"] * g["ow"] * h * w
    cost = _FFT_COST if current_arch() in (None, "cpu") else _FFT_COST_OTHER
    fft = cost * g["N0"] * g["N1"] * math.log2(g["N0"] * g["N1"])
    return "direct" if direct <= fft else "fft"


_FFT_COST = 10.0  # measured on the CPU backend: an FFT-path "unit" costs ~10 direct multiply-adds
# GPU archs run the direct path one short item per 8 outputs (massively parallel) but each FFT
# work item serially; on lavapipe a unit costs ~110 multiply-adds (160x120, 16x16: 316 vs 65 ms).
_FFT_COST_OTHER = 100.0

# Work buffers (not results) of the last few match_template geometries, so that one-shot calls in a
# loop do not allocate ~MBs of Taichi ndarrays every frame. Only match_template uses it.
_WORKSPACES = {}


class TemplateMatcher(MatcherBase):
    """A template prepared for matching against image after image of one shape.

    Parameters
    ----------
    template : ndarray, shape (h, w) or (h, w, 3)
        uint8, uint16 or float32, finite.
    image_shape : tuple
        Shape of one image, ``(H, W)`` or ``(H, W, 3)`` (a batch's shape is accepted too).
    method : {"auto", "direct", "fft"}
        Numerator path; ``"auto"`` picks by :func:`choose_method`. The chosen path is in
        ``.method`` (``"constant"`` when every template channel is flat: the surface is all zeros).

    Notes
    -----
    Construction computes the template's zero-mean channels, their norms and (FFT path) their
    spectra once, and allocates the work buffers; :meth:`surface` then costs only the per-frame
    work (on the CPU with frames of 256 x 256 and up the spectra are computed inside the first
    surface's launch). Use it from the thread that initialised Taichi.
    """

    def __init__(self, template, image_shape, *, method="auto", _shared=False):
        ensure_init()
        super().__init__(template, image_shape, method)
        H, W = self.image_shape[:2]
        h, w = self.template.shape[:2]
        C = 1 if self.template.ndim == 2 else 3
        self._C = C
        self._h, self._w, self._H, self._W = h, w, H, W
        self.method = choose_method((H, W), (h, w)) if method == "auto" else method
        if method == "auto" and current_arch() != "cpu" and C * h * w > MAX_ITEM_ITERATIONS:
            self.method = "fft"

        self._method = self.method  # the numerator path, kept while a flat template makes it "constant"
        self._bufs = {}
        self._vec = current_arch() == "cpu"  # vector-scratch FFT kernels (see _fft.vector_codegen)
        self._L = LANES if self._vec else 1  # sequences per FFT work item
        if _shared:
            self._share_buffers()
        self._template_stats()
        if self.method == "direct" and current_arch() != "cpu" and C * h * w > MAX_ITEM_ITERATIONS:
            raise ValueError(
                f"method='direct' with a {h}x{w}x{C} template needs {C * h * w} loop iterations per work "
                f"item, more than the {current_arch()} backend runs reliably here (Mesa lavapipe stops "
                f"shader loops after ~65k iterations); use method='fft' or 'auto'")
        if self.method == "fft":
            self._prepare_fft()

    def _template_stats(self):
        """The template's zero-mean channels, their means and inverse norms, and ``.method``."""
        h, w, C = self._h, self._w, self._C
        t64 = self.template.astype(np.float64).reshape(h, w, C)
        means = t64.mean(axis=(0, 1))
        zero = t64 - means
        var = (zero * zero).sum(axis=(0, 1))
        sq = (t64 * t64).sum(axis=(0, 1))
        ok = (var > ZERO_VARIANCE_RTOL * sq) & (var > 0)
        self._rinv = np.where(ok, 1.0 / np.sqrt(np.where(ok, var, 1.0)), 0.0).astype(np.float32)
        self._mu = means.astype(np.float32)
        self._tz = np.ascontiguousarray(zero.transpose(2, 0, 1), dtype=np.float32)  # (C, h, w)
        # every channel of the template flat: the surface is all 0
        self.method = self._method if np.any(self._rinv) else "constant"

    def set_template(self, template):
        """Replace the template by another of the same shape, keeping the work buffers.

        For a tracker that updates its template: the same surfaces as a new
        ``TemplateMatcher(template, image_shape, method=...)`` without allocating its buffers
        again; on the CPU backend with frames of 256 x 256 and up, the new template's transform
        runs inside the next surface's launch (as in a one-shot :func:`match_template`).

        Parameters
        ----------
        template : ndarray, shape (h, w) or (h, w, 3)
            The shape and channel count of the current template; uint8, uint16 or float32, finite.
        """
        super().set_template(template)
        self._template_stats()
        if self.method == "fft":
            self._prepare_fft()

    # ---------------------------------------------------------------- buffers
    def _buf(self, name, dtype, shape):
        key = (name, shape)
        b = self._bufs.get(key)
        if b is None:
            b = ti.ndarray(dtype, shape=shape)
            self._bufs[key] = b
        return b

    def _share_buffers(self):
        """Take work buffers from a recent matcher of the same geometry (one-shot calls reuse them)."""
        key = (self._H, self._W, self._C, self._h, self._w, self.method, current_arch())
        bufs = _WORKSPACES.pop(key, None)
        if bufs is not None:
            self._bufs = bufs
        _WORKSPACES[key] = self._bufs
        while len(_WORKSPACES) > 4:
            _WORKSPACES.pop(next(iter(_WORKSPACES)))

    def _scratch(self, name, workers, n):  # see _fft.scratch / _fft.inplace_scratch
        if self._vec:
            key = (name, workers, n, "vec")
            b = self._bufs.get(key)
            if b is None:
                b = self._bufs[key] = _fft.inplace_scratch(workers, n, self._L)
            return b
        return self._buf(name, ti.f32, (workers * 4 * n * self._L,))

    def _spectrum_bufs(self, planes):
        """The spectrum between the FFT passes, a tuple of the kernels' array arguments: real and
        imaginary parts ``(planes, N0, N1)``, or for the CPU kernels one array of LANES-vectors in
        row-group layout: for each plane and group of LANES rows, the real then the imaginary parts
        of its N1 columns (``2 * N1`` vectors, the layout of :func:`._fft.inplace_func`, so the
        row transforms run in place there)."""
        N0, N1 = self._g["N0"], self._g["N1"]
        if not self._vec:
            return self._buf("Zre", ti.f32, (planes, N0, N1)), self._buf("Zim", ti.f32, (planes, N0, N1))
        key = ("Zv", planes, N0, N1)
        if key not in self._bufs:
            self._bufs[key] = (ti.Vector.ndarray(LANES, ti.f32, shape=(planes * -(-N0 // LANES) * 2 * N1,)),)
        return self._bufs[key]

    def _fft_kernels(self, template_mode=False, elem=None):
        """(rows forward, columns, rows inverse) kernels and the context to launch them in (``elem``:
        the CPU kernels' frame dtype)."""
        g, L = self._g, self._L
        if self._vec:
            return (rows_fwd_kernel_v(g["N0"], g["N1"], L, elem), cols_kernel_v(g["N0"], g["N1"], template_mode, L),
                    rows_inv_kernel_v(g["N0"], g["N1"], L, self._C), _fft.vector_codegen())
        return (rows_fwd_kernel(g["N1"], L), cols_kernel(g["N0"], g["N1"], template_mode, L),
                rows_inv_kernel(g["N1"], L), contextlib.nullcontext())

    def _prepare_fft(self):
        """The FFT path's geometry, twiddles and buffers, and the template's spectrum; on the CPU
        one-launch path the spectrum is left to the next frame's launch (``self._pending``: one
        compiled kernel for the geometry instead of two)."""
        g = fft_geometry(self._H, self._W, self._h, self._w)
        self._g = g
        C, h, w, N0, N1 = self._C, self._h, self._w, g["N0"], g["N1"]
        self._tw0 = _fft.twiddles(N0)
        self._tw1 = _fft.twiddles(N1)
        if self._vec:  # the template's spectrum as LANES-column vectors, column group after column group
            key = ("Tv", C, N0, N1)
            if key not in self._bufs:
                self._bufs[key] = (ti.Vector.ndarray(LANES, ti.f32, shape=(C, N1 // LANES, N0)),
                                   ti.Vector.ndarray(LANES, ti.f32, shape=(C, N1 // LANES, N0)))
            self._Tre, self._Tim = self._bufs[key]
        else:
            self._Tre = self._buf("Tre", ti.f32, (C, N0, N1))
            self._Tim = self._buf("Tim", ti.f32, (C, N0, N1))
        Z = self._spectrum_bufs(C)
        timg = np.ascontiguousarray(self.template.reshape(1, h, w, C), dtype=np.float32)  # one kernel for all dtypes
        if self._vec:
            timg = self._planes(timg, keep=False)
        L = self._L
        G1 = (h + L - 1) // L
        self._pending = None
        if self._vec and self._H * self._W >= PIPELINE_MIN_PIXELS:
            self._pending = (timg, 1.0 / (N0 * N1))
            return
        wk = worker_count(C * G1)
        wk2 = worker_count(C * (N1 // L))
        S2 = self._scratch("t2", wk2, N0)
        if self._vec:  # one launch; the rows are transformed in place in Z
            with _fft.vector_codegen():
                template_kernel_v(N0, N1)(timg, self._mu, *Z, self._Tre, self._Tim, S2, *self._tw1, *self._tw0,
                                           C, h, w, wk, wk2, 1.0 / (N0 * N1))
            return
        S = self._scratch("t1", wk, N1)
        rows_fwd, cols, _, ctx = self._fft_kernels(template_mode=True)
        with ctx:
            rows_fwd(timg, self._mu, *Z, S, *self._tw1, 1, h, C, w, 0, 0, wk)
            cols(*Z, self._Tre, self._Tim, S2, *self._tw0, C, C, h, 0, 1.0 / (N0 * N1), wk2)

    def _planes(self, frames, keep=True):
        """Frames ``(T, H, W, C)`` as the CPU kernels read them: ``(T * C, H, Wp / 8, 8)``, plane
        after plane, each row padded with zeros to ``Wp``, a multiple of 8, so that 8 columns are
        one vector load. Gray frames of such a width whose data is aligned to 64 bytes are a view
        (the vector loads may be aligned ones, which fault on a misaligned address); others are
        copied (colour de-interleaved by ``cv2.split``: 0.09 ms a 640x480 frame, NumPy's
        strided copy 0.38) into a kept buffer (``keep``) whose padding stays 0."""
        T, H, W, C = frames.shape
        Wp = -(-W // LANES) * LANES
        if C == 1 and Wp == W and frames.ctypes.data % ALIGN == 0:
            return frames.reshape(T, H, Wp // LANES, LANES)
        key = ("planes", T, H, W, C, frames.dtype.str)
        buf = self._bufs.get(key) if keep else None
        if buf is None:
            buf = aligned_zeros((T * C, H, Wp), frames.dtype)
            if keep:
                self._bufs[key] = buf
        if C == 1:
            buf[:, :, :W] = frames[..., 0]
        elif Wp == W:
            for t in range(T):
                cv2.split(frames[t], [buf[t * C + c] for c in range(C)])
        else:
            buf[:, :, :W] = frames.transpose(0, 3, 1, 2).reshape(T * C, H, W)
        return buf.reshape(T * C, H, Wp // LANES, LANES)

    # ---------------------------------------------------------------- matching
    def surface(self, image):
        """Correlation surface of one image ``(sh, sw)`` or of a batch ``(T, sh, sw)``, float32."""
        return self._surface(image)

    def _surface(self, image, partials=None):
        """:meth:`surface`; ``partials = (rmax, rarg, rsum, rsq, x0, x1)`` (``(T, sh)`` arrays) are
        filled with the per-row statistics by the CPU FFT path when given."""
        ensure_init()
        batched, T = self._check(image)
        H, W, C = self._H, self._W, self._C
        oh, ow = self.surface_shape
        frames = np.ascontiguousarray(image).reshape(T, H, W, C)
        if current_arch() != "cpu" and frames.dtype != np.float32:
            # exact for uint8/uint16; saves compiling every kernel once per dtype on slow-compiling
            # backends (the CPU backend reads the narrow dtypes directly: less memory traffic)
            frames = frames.astype(np.float32)
        if self.method == "constant":
            out = np.zeros((T, oh, ow), np.float32)
            return out if batched else out[0]
        out = np.empty((T, oh, ow), np.float32)
        if self.method == "fft":
            budget = _CPU_PLANE_ELEMS if self._vec else _MAX_PLANE_ELEMS
            per = max(1, budget // (C * self._g["N0"] * self._g["N1"]))
        else:
            per = max(1, _MAX_PLANE_ELEMS // (C * oh * ow))
        per = min(per, T)
        for t0 in range(0, T, per):
            t1 = min(T, t0 + per)
            chunk = frames[t0:t1]
            res = out[t0:t1] if current_arch() == "cpu" else np.empty((t1 - t0, oh, ow), np.float32)
            part = None if partials is None else tuple(a[t0:t1] for a in partials[:4]) + tuple(partials[4:])
            self._run(chunk, res, part)
            if res is not out[t0:t1]:
                out[t0:t1] = res
        return out if batched else out[0]

    def _inv_std(self, frames, Tn, planes=None, launch=True, workers=None):
        """Denominators ``1 / sqrt(window variance sum)`` of ``Tn`` frames ``(Tn, H, W, C)``; on CPU
        with the FFT path from ``planes`` (``_planes``) in the row-group layout, and with
        ``launch=False`` only its buffers (``workers`` scratch rows), chunks per plane and variant
        are returned (for the single-launch kernel)."""
        H, W, C, h, w = self._H, self._W, self._C, self._h, self._w
        oh, ow = self.surface_shape
        P = Tn * C
        vec = self._vec and self.method == "fft"  # the row-group layout the CPU FFT kernels read
        if vec:
            key = ("invv", P, oh, ow)
            if key not in self._bufs:
                self._bufs[key] = ti.Vector.ndarray(LANES, ti.f32, shape=(P, -(-oh // LANES), ow))
            inv = self._bufs[key]
        else:
            inv = self._buf("inv", ti.f32, (P, oh, ow))
        if current_arch() != "cpu":
            rows = max(1, min(oh, MAX_ITEM_ITERATIONS // 4 - h))
            cols = max(1, min(ow, MAX_ITEM_ITERATIONS // 4 - w))
            c1 = self._buf("c1g", ti.f64, (P, oh, W))
            c2 = self._buf("c2g", ti.f64, (P, oh, W))
            col_sums_kernel(frames, c1, c2, Tn, H, W, C, h, rows)
            row_sums_kernel(c1, c2, inv, P, oh, ow, w, cols, float(h * w), ZERO_VARIANCE_RTOL)
            return inv
        # chunks per plane; each restarts the column sums (h rows of reads). The one-launch kernel
        # claims them one at a time beside the other stages' items, so 2 per CPU thread balance
        # the load there.
        threads = ti.lang.impl.current_cfg().cpu_max_num_threads
        per = 4 if launch else 2
        nch = max(1, min(-(-oh // LANES), -(-per * threads // P)))
        wk = worker_count(P * nch) if workers is None else workers
        if vec:
            wb = -(-W // LANES)
            integer = frames.dtype == np.uint8 and h * w * 255 * 255 < 2**32
            st = ti.u32 if integer else ti.f64
            key = ("denv", wk, W, ow, integer)
            if key not in self._bufs:
                mk = ti.Vector.ndarray
                self._bufs[key] = (mk(LANES, st, shape=(wk, wb)), mk(LANES, st, shape=(wk, wb)),
                                   mk(LANES, st, shape=(wk, wb + 2)), mk(LANES, st, shape=(wk, wb + 2)),
                                   mk(LANES, ti.f32, shape=(wk, LANES * -(-ow // LANES))))
            c1, c2, p1, p2, rbuf = self._bufs[key]
            variant = (integer, frames.dtype.str)
            if not launch:  # the arguments of the single-launch pipeline
                return inv, (c1, c2, p1, p2, rbuf), nch, variant
            with _fft.vector_codegen():
                inv_std_kernel_x(*variant)(planes, inv, c1, c2, p1, p2, rbuf, Tn, H, W, C, h, w, nch, wk,
                                            ZERO_VARIANCE_RTOL)
            return inv
        c1 = self._buf("c1", ti.f64, (wk, W))
        c2 = self._buf("c2", ti.f64, (wk, W))
        inv_std_kernel(frames, inv, c1, c2, Tn, H, W, C, h, w, nch, wk, ZERO_VARIANCE_RTOL)
        return inv

    def _run(self, frames, out, partials=None):
        Tn = frames.shape[0]
        C, h, w, H = self._C, self._h, self._w, self._H
        oh, ow = self.surface_shape
        planes = None
        if self._vec and self.method == "fft":
            planes = self._planes(frames)
            if H * self._W >= PIPELINE_MIN_PIXELS:
                self._run_pipeline(frames, planes, Tn, out, partials)
                return
        inv = self._inv_std(frames, Tn, planes)
        if self.method == "direct":
            direct_kernel(frames, self._tz, self._mu, inv, self._rinv, out, Tn, C, h, w, oh, ow)
            return
        g = self._g
        N0, N1, P = g["N0"], g["N1"], Tn * C
        Z = self._spectrum_bufs(P)
        L = self._L
        wk1 = worker_count(P * ((H + L - 1) // L))
        wk2 = worker_count(P * (N1 // L))
        S2 = self._scratch("s2", wk2, N0)
        wk3 = worker_count(Tn * ((oh + L - 1) // L))
        S1 = S3 = ()  # the CPU forms transform the rows in place in Z
        if not self._vec:
            S1 = (self._scratch("s1", wk1, N1),)
            S3 = (self._scratch("s3", wk3, N1),)
        rows_fwd, cols, rows_inv, ctx = self._fft_kernels(elem=frames.dtype.str)
        with ctx:
            rows_fwd(frames if planes is None else planes, self._mu, *Z, *S1, *self._tw1, Tn, H, C, g["Wa"], g["xb"], g["Wb"], wk1)
            cols(*Z, self._Tre, self._Tim, S2, *self._tw0, P, C, H, oh, 1.0, wk2)
            if self._vec:
                rows_inv(*Z, *self._tw1, inv, self._rinv, out, Tn, oh, ow, g["owa"], wk3, *self._stats_args(partials),
                         int(partials is not None))
            else:
                rows_inv(*Z, *S3, *self._tw1, inv, self._rinv, out, Tn, C, oh, ow, g["owa"], wk3)

    def _stats_args(self, partials):
        """The per-row statistics arguments of the CPU inverse row pass: ``partials`` or dummies."""
        if partials is not None:
            return tuple(np.ascontiguousarray(a) for a in partials[:4]) + tuple(partials[4:])
        if "nostats" not in self._bufs:
            self._bufs["nostats"] = (np.zeros((1, 1), np.float32), np.zeros((1, 1), np.int32),
                                     np.zeros((1, 1)), np.zeros((1, 1)), 0, 1)
        return self._bufs["nostats"]

    def _run_pipeline(self, frames, img, Tn, out, partials):
        """CPU FFT path: denominators, the three transform passes and (optionally) the per-row
        statistics in one kernel launch (see :func:`fft_pipeline_kernel_v`); ``img``: the frames
        as ``_planes``."""
        C, H, W, h, w = self._C, self._H, self._W, self._h, self._w
        oh, ow = self.surface_shape
        g = self._g
        N0, N1, P = g["N0"], g["N1"], Tn * C
        threads = ti.lang.impl.current_cfg().cpu_max_num_threads
        workers = _PIPELINE_WORKERS or threads  # participants (scratch rows)
        inv, sums, nch, variant = self._inv_std(frames, Tn, img, launch=False, workers=workers)
        Z = self._spectrum_bufs(P)
        pending, self._pending = self._pending, None
        S2 = self._scratch("s2", workers, N0)
        part = self._stats_args(partials)
        kern = fft_pipeline_kernel_v(N0, N1, C, *variant, threads == 1)
        geom = np.zeros(GEOM_LEN, np.int32)
        geom[:15] = (Tn, H, W, h, w, nch, workers, g["Wa"], g["xb"], g["Wb"], oh, ow, g["owa"], *part[4:])
        geom[PIPELINE_FLAGS] = (FLAG_STATS if partials is not None else 0) | (FLAG_TEMPLATE if pending is not None else 0)
        if "notemplate" not in self._bufs:
            self._bufs["notemplate"] = (aligned_zeros((1, 1, 1, LANES), np.float32), 0.0)
        extra = self._bufs["notemplate"]
        if pending is not None:  # the template's spectrum first, in the same launch
            extra = pending
        with _fft.vector_codegen():
            kern(img, inv, *sums, self._mu, *Z, S2, *self._tw1, *self._tw0, self._Tre, self._Tim,
                 self._rinv, out, *part[:4], geom, ZERO_VARIANCE_RTOL, *extra)

    def stats(self, image, region=None):
        """``(surface, SurfaceStats)`` for one image or a batch (see :func:`surface_stats`).

        On CPU with the FFT path the per-row statistics come out of the last surface pass (the same
        numbers, one pass over the surface fewer)."""
        if not (self._vec and self.method == "fft"):
            s = self.surface(image)
            return s, surface_stats(s, region)
        batched, T = self._check(image)
        sh, sw = self.surface_shape
        x0, y0, x1, y1 = check_region(region, sh, sw)
        partials = (np.empty((T, sh), np.float32), np.empty((T, sh), np.int32),
                    np.empty((T, sh), np.float64), np.empty((T, sh), np.float64), x0, x1)
        s = self._surface(image, partials)
        return s, combine_stats(*partials[:4], sh, sw, y0, y1, batched)


def match_template(image, template, *, method="auto"):
    """Zero-mean normalised cross-correlation surface (OpenCV ``TM_CCOEFF_NORMED``), in Taichi.

    Parameters
    ----------
    image : ndarray, shape (H, W), (H, W, 3), (T, H, W) or (T, H, W, 3)
        uint8, uint16 or float32; with a gray ``(h, w)`` template a 3-D image is a batch of gray
        frames, with a colour ``(h, w, 3)`` template it is one colour image.
    template : ndarray, shape (h, w) or (h, w, 3)
        uint8, uint16 or float32, ``h <= H``, ``w <= W``.
    method : {"auto", "direct", "fft"}
        Numerator path (same result; ``"auto"`` takes the cheaper one).

    Returns
    -------
    ndarray, float32, shape (H - h + 1, W - w + 1) or (T, H - h + 1, W - w + 1)
        Scores in [-1, 1]; 0 where the window or the template has zero variance. For colour, the
        mean of the three per-channel surfaces.
    """
    ensure_init()
    batched, T, H, W, C = check_match_inputs(image, template)
    shape = (H, W) if C == 1 else (H, W, 3)
    return TemplateMatcher(template, shape, method=method, _shared=True).surface(image)
