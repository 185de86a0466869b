"""Correlation surfaces: vibrotrack's Taichi NCC against cv2.matchTemplate(TM_CCOEFF_NORMED).

Measures ms per frame at 640x480 and 1280x720, templates 16..128 px, gray and RGB, uint8, uint16
and float32, for ``match_template`` (one call: template prepared every time),
``TemplateMatcher.surface`` (template prepared once, as a tracker uses it) on one frame (and on a
batch, uint8), and OpenCV in the same rounds on the same inputs (RGB: one cv2 call per channel and
their mean, the quantity docs/method.md §2.1 defines; OpenCV's own pooled 3-channel call is timed as
well).

Run with ``vibrotrack bench correlation`` (``--quick``, ``--arch``, ``--sizes``).
"""

import math

import cv2
import numpy as np

from vibrotrack.bench.records import (kernel_wanted, record, references_wanted, size_label, square_sizes,
                                      time_interleaved)

SUITE = "correlation"
SIZES = [(480, 640), (720, 1280)]
TEMPLATES = [16, 32, 64, 96, 128]
BATCH = 8


def _cv2_gray(img, tpl):
    return cv2.matchTemplate(img, tpl, cv2.TM_CCOEFF_NORMED)


def _cv2_rgb_mean(img, tpl):
    return sum(cv2.matchTemplate(np.ascontiguousarray(img[..., c]), np.ascontiguousarray(tpl[..., c]),
                                 cv2.TM_CCOEFF_NORMED) for c in range(3)) / 3.0


#: Input dtypes: uint8 (8-bit cameras), uint16 (12-bit values, as high-speed cameras store them),
#: float32 (0..1). OpenCV's matchTemplate takes only 8-bit and float32 images, so its uint16 peer
#: converts the frame and the template to float32 inside the timed call, as a user of it must.
DTYPES = ("uint8", "uint16", "float32")
_ITEMSIZE = {"uint8": 1, "uint16": 2, "float32": 4}


def _random_frames(rng, shape, dtype):
    if dtype == "uint8":
        return rng.integers(0, 256, shape, dtype=np.uint8)
    if dtype == "uint16":
        return rng.integers(0, 4096, shape, dtype=np.uint16)
    return rng.random(shape, dtype=np.float32)


def _cv2_input(a):
    return a.astype(np.float32) if a.dtype == np.uint16 else a


def _cv2_one(img, tpl):
    """OpenCV's surface of one frame: gray, or the mean of the three channels' scores."""
    img, tpl = _cv2_input(img), _cv2_input(tpl)
    if img.ndim == 2:
        return _cv2_gray(img, tpl)
    return _cv2_rgb_mean(img, tpl)


def fft_ops(H, W, h, w):
    """Operations of the FFT path for one channel of one ``H x W`` frame and an ``h x w`` template,
    counted for the transforms it runs (:func:`~vibrotrack.kernels._correlation.spectral.fft_geometry`:
    the frame's left and right halves packed as the real and imaginary parts of one ``N0 x N1``
    complex plane) at the conventional ``5 n log2 n`` operations of a complex transform of ``n``
    points: the forward row transforms of the ``H`` image rows (the padding rows are zeros and not
    transformed), the forward and inverse column transforms of all ``N1`` columns, the product with
    the template's spectrum between them (a complex multiply, 6 a point) and the inverse row
    transforms of the ``oh`` output rows."""
    from vibrotrack.kernels._correlation.spectral import fft_geometry

    g = fft_geometry(H, W, h, w)
    N0, N1 = g["N0"], g["N1"]
    row = 5 * N1 * math.log2(N1)
    col = 5 * N0 * math.log2(N0)
    return (H + g["oh"]) * row + N1 * 2 * col + 6 * N0 * N1


def roofline_work(record):
    """Bytes and operations per correlation output of a correlation record (see
    :mod:`vibrotrack.bench.roofline`), counted for the method the record ran.

    Each output of a ``t x t`` template over ``c`` channels costs, per channel, its normalisation
    (window sum and sum of squares from integral images, the variance, a square root, a division:
    10) and its share of the numerator: with ``method="direct"`` the direct sum of docs/method.md
    §2.1 (a multiply-add per template pixel, ``2 t^2``), with ``"fft"`` the frame's transforms
    (:func:`fft_ops`) spread over its outputs. Bytes: the float32 output written (4) and the frame
    read once (its ``c`` samples per pixel of the dtype's size, spread over the outputs).
    """
    p = record["params"]
    if "template" not in p or "x" not in record["size"]:
        return None
    w, h = (int(v) for v in record["size"].split("x"))
    t, c = p["template"], p.get("channels", 1)
    outputs = (h - t + 1) * (w - t + 1)
    itemsize = _ITEMSIZE.get(p.get("dtype", "uint8"), 1)
    if p.get("method") == "fft":
        numerator = fft_ops(h, w, t, t) / outputs
    else:
        numerator = 2 * t * t
    return {"unit": "output", "units_per_item": outputs, "bytes": 4 + c * itemsize * w * h / outputs,
            "ops": c * (numerator + 10)}


def run_suite(quick=False, sizes=None, templates=None, repeats=None, dtypes=None):
    """Run the benchmark; returns a list of :func:`vibrotrack.bench.records.record` dicts.

    Parameters
    ----------
    quick : bool
        A smoke run: one 160x120 uint8 frame, templates 16 and 32, 5 timed rounds.
    sizes : list, optional
        Frame sizes (``"640x480"``, ``512`` or ``(H, W)``); default 640x480 and 1280x720.
    templates : list of int, optional
        Square template sizes (those larger than a frame are skipped).
    repeats : int, optional
    dtypes : list of str, optional
        Input dtypes (default :data:`DTYPES`; uint8 alone with ``quick``).

    Each configuration (size, gray or RGB, dtype, template) gives records for ``TemplateMatcher``
    (prepared template, one frame), ``match_template`` (one call, template prepared inside) and
    OpenCV, timed in alternating rounds (:func:`~vibrotrack.bench.records.time_interleaved`), with
    the same ``kernel``/``size``/``params`` for ours and OpenCV's; RGB adds OpenCV's pooled
    3-channel score to those rounds. uint8 adds ``TemplateMatcher`` on a batch of ``BATCH`` frames
    (ms per frame) against OpenCV frame by frame, alternated likewise.
    """
    from vibrotrack import kernels

    kernels.ensure_init()
    shapes = square_sizes(sizes, [(120, 160)] if quick else SIZES)
    templates = templates or ([16, 32] if quick else TEMPLATES)
    dtypes = list(dtypes or (["uint8"] if quick else DTYPES))
    repeats = repeats or (5 if quick else 9)  # >= 5 timed rounds: the method (bench/README.md, schema.json)
    # and >= 1 s of timed rounds: single frames take 1-60 ms, and this machine's slow spells last
    # ~0.1 s; alternating spreads them over ours and OpenCV's alike
    min_time = 0.0 if quick else 1.0
    rng = np.random.default_rng(0)
    out = []
    for H, W in shapes:
        size = size_label((H, W))
        for channels in (1, 3):
            shape = (H, W) if channels == 1 else (H, W, 3)
            for dtype in dtypes:
                img = _random_frames(rng, shape, dtype)
                batch = _random_frames(rng, (BATCH,) + shape, dtype) if dtype == "uint8" and not quick else None
                for t in templates:
                    if t > min(H, W):
                        continue
                    y, x = (H - t) // 3, (W - t) // 2
                    tpl = img[y:y + t, x:x + t].copy()
                    out += _configuration(kernels, img, tpl, batch, size, H * W, channels, dtype, t, quick,
                                          repeats, min_time)
    return out


def _configuration(kernels, img, tpl, batch, size, pixels, channels, dtype, t, quick, repeats, min_time):
    """The records of one frame, template and dtype (see :func:`run_suite`)."""
    matcher = kernels.TemplateMatcher(tpl, img.shape)
    params = {"template": t, "channels": channels, "dtype": dtype, "method": matcher.method}
    ref_src = cv2.matchTemplate if channels == 1 else _cv2_rgb_mean
    fns = {}
    if kernel_wanted("TemplateMatcher"):
        fns["TemplateMatcher"] = lambda: matcher.surface(img)
    if kernel_wanted("match_template"):
        fns["match_template"] = lambda: kernels.match_template(img, tpl)
    if references_wanted():
        fns["opencv"] = lambda: _cv2_one(img, tpl)
        if channels == 3 and not quick:
            pooled_in = _cv2_input(img), _cv2_input(tpl)
            fns["opencv-pooled"] = lambda: cv2.matchTemplate(*pooled_in, cv2.TM_CCOEFF_NORMED)
    out = []

    def rec(kernel, impl, timing, items, prm, source):
        out.append(record(SUITE, kernel, impl, size, timing, items, "frames/s", params=dict(prm), pixels=pixels,
                          source=source))

    if fns:
        tm = time_interleaved(fns, repeats=repeats, min_time=min_time,
                              sync=[k for k in fns if not k.startswith("opencv")])
        for kernel in ("TemplateMatcher", "match_template"):
            if kernel in tm:
                rec(kernel, "taichi", tm[kernel], 1, params, getattr(kernels, kernel))
            if "opencv" in tm:  # one measurement, recorded beside each of our kernels (the same work)
                rec(kernel, "opencv", tm["opencv"], 1, params, ref_src)
        if "opencv-pooled" in tm:
            rec("match_template", "opencv-pooled", tm["opencv-pooled"], 1,
                {**params, "note": "OpenCV's own 3-channel score (pooled, not the channel mean)"}, cv2.matchTemplate)
    if batch is not None:
        pbatch = {**params, "batch": BATCH}
        fns = {}
        if kernel_wanted("TemplateMatcher"):
            fns["TemplateMatcher"] = lambda: matcher.surface(batch)
        if references_wanted():
            fns["opencv"] = lambda: [_cv2_one(f, tpl) for f in batch]
        if fns:
            tb = time_interleaved(fns, repeats=repeats, min_time=min_time, sync=["TemplateMatcher"])
            if "TemplateMatcher" in tb:
                rec("TemplateMatcher", "taichi", tb["TemplateMatcher"], BATCH, pbatch, kernels.TemplateMatcher)
            if "opencv" in tb:
                rec("TemplateMatcher", "opencv", tb["opencv"], BATCH, pbatch, ref_src)
    return out


def plot_records(rows, path, title=""):
    """The suite's figure: each configuration's speed relative to OpenCV (OpenCV's time over ours,
    > 1 faster; the dashed line is 2x), bars per template size, one panel per frame size and input
    dtype; gray and RGB, one frame per call, batches of 8 and ``match_template`` (template prepared
    on every call). The harness draws it instead of its generic throughput plot (``plot_run``).
    Returns ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def ms(r):
        return r["ms_per_item"]

    ours = [r for r in rows if r["impl"] == "taichi"]
    sizes = list(dict.fromkeys(r["size"] for r in ours))
    dtypes = list(dict.fromkeys(r["params"].get("dtype", "uint8") for r in ours))
    series = [("TemplateMatcher", None, "TemplateMatcher, one frame"), ("TemplateMatcher", BATCH, f"batch of {BATCH}"),
              ("match_template", None, "match_template (one-shot)")]
    fig, axes = plt.subplots(len(dtypes), len(sizes), figsize=(6.0 * len(sizes), 3.6 * len(dtypes)), squeeze=False)
    for row, dtype in zip(axes, dtypes):
        for ax, size in zip(row, sizes):
            labels, x = [], 0
            xt, xl = [], []
            for channels in (1, 3):
                tpls = sorted({r["params"]["template"] for r in ours if r["size"] == size
                               and r["params"]["channels"] == channels and r["params"].get("dtype", "uint8") == dtype})
                for t in tpls:
                    for i, (kernel, batch, name) in enumerate(series):
                        def pick(impl):
                            for r in rows:
                                p = r["params"]
                                if (r["kernel"] == kernel and r["impl"] == impl and r["size"] == size
                                        and p["channels"] == channels and p["template"] == t
                                        and p.get("batch") == batch and p.get("dtype", "uint8") == dtype):
                                    return r
                        a, b = pick("taichi"), pick("opencv")
                        if a is None or b is None:
                            continue
                        ax.bar(x + i * 0.27, ms(b) / ms(a), width=0.26, color=f"C{i}",
                               label=name if name not in labels else None)
                        labels.append(name)
                    xt.append(x + 0.27)
                    xl.append(f"{'gray' if channels == 1 else 'RGB'}\n{t}")
                    x += 1
                x += 0.5
            ax.axhline(1.0, color="k", lw=0.8)
            ax.axhline(2.0, color="k", lw=0.6, ls="--")
            ax.set_xticks(xt)
            ax.set_xticklabels(xl, fontsize=7)
            ax.set_ylabel("OpenCV time / ours (> 1: faster)")
            ax.set_title(f"correlation {size}, {dtype}: template size", fontsize=10)
            ax.grid(True, axis="y", alpha=0.3)
            ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
