"""Correlation surfaces: vibrotrack's Taichi NCC against cv2.matchTemplate(TM_CCOEFF_NORMED).

Measures ms per frame at 640x480 and 1280x720, templates 16..128 px, gray and RGB, for
``match_template`` (one call: template prepared every time), ``TemplateMatcher.surface`` (template
prepared once, as a tracker uses it) on one frame and on a batch, and OpenCV in the same run on the
same inputs (RGB: one cv2 call per channel and their mean, the quantity docs/method.md §2.1 defines; OpenCV's
own pooled 3-channel call is timed as well).

Run with ``vibrotrack bench correlation`` (``--quick``, ``--arch``, ``--sizes``).
"""

import cv2
import numpy as np

from vibrotrack.bench.records import kernel_wanted, record, references_wanted, size_label, square_sizes, time_call

SUITE = "correlation"
SIZES = [(480, 640), (720, 1280)]
TEMPLATES = [16, 32, 64, 96, 128]
BATCH = 8


def _cv2_gray(img, tpl):
    return cv2.matchTemplate(img, tpl, cv2.TM_CCOEFF_NORMED)


def _cv2_rgb_mean(img, tpl):
    return sum(cv2.matchTemplate(np.ascontiguousarray(img[..., c]), np.ascontiguousarray(tpl[..., c]),
                                 cv2.TM_CCOEFF_NORMED) for c in range(3)) / 3.0


def roofline_work(record):
    """Bytes and operations per correlation output of a correlation record, counted for the direct
    form of docs/method.md §2.1 (see :mod:`vibrotrack.bench.roofline`).

    An output of a ``t x t`` template over ``c`` channels is ``2 t^2 c`` operations of the direct sum
    (a multiply-add per template pixel and channel), plus its normalisation, counted 10 (window sum
    and sum of squares from integral images, the variance, a square root, a division) per channel.
    Bytes: the float32 output written (4) and the frame read once (its ``c`` bytes per pixel, spread
    over the outputs). A spectral (FFT) method does fewer operations than this count, so its compute
    fraction can pass 1: the column then says how far it beats the direct form's roof.
    """
    p = record["params"]
    if "template" not in p or "x" not in record["size"]:
        return None
    w, h = (int(v) for v in record["size"].split("x"))
    t, c = p["template"], p.get("channels", 1)
    outputs = (h - t + 1) * (w - t + 1)
    return {"unit": "output", "units_per_item": outputs, "bytes": 4 + c * w * h / outputs,
            "ops": 2 * t * t * c + 10 * c}


def run_suite(quick=False, sizes=None, templates=None, repeats=None):
    """Run the benchmark; returns a list of :func:`vibrotrack.bench.records.record` dicts.

    Parameters
    ----------
    quick : bool
        A smoke run: one 160x120 frame, templates 16 and 32, 3 timed runs.
    sizes : list, optional
        Frame sizes (``"640x480"``, ``512`` or ``(H, W)``); default 640x480 and 1280x720.
    templates : list of int, optional
        Square template sizes (those larger than a frame are skipped).
    repeats : int, optional

    Each configuration gives records for ``TemplateMatcher`` (prepared template, one frame),
    ``match_template`` (one call, template prepared inside), ``TemplateMatcher`` on a batch of
    ``BATCH`` frames (ms per frame), and OpenCV with the same ``kernel``/``size``/``params`` as ours.
    """
    from vibrotrack import kernels

    kernels.ensure_init()
    shapes = square_sizes(sizes, [(120, 160)] if quick else SIZES)
    templates = templates or ([16, 32] if quick else TEMPLATES)
    repeats = repeats or (5 if quick else 7)  # >= 5 timed runs: the method (bench/README.md, schema.json)
    # and >= 0.5 s of timed calls: single frames take 1-30 ms, and this machine's slow spells last
    # ~0.1 s, which can hold a whole median of 7 short calls (ours and OpenCV's alike)
    min_time = 0.0 if quick else 0.5
    rng = np.random.default_rng(0)
    out = []
    for H, W in shapes:
        for channels in (1, 3):
            shape = (H, W) if channels == 1 else (H, W, 3)
            img = rng.integers(0, 256, shape, dtype=np.uint8)
            batch = rng.integers(0, 256, (BATCH,) + shape, dtype=np.uint8)
            for t in templates:
                if t > min(H, W):
                    continue
                y, x = (H - t) // 3, (W - t) // 2
                tpl = img[y:y + t, x:x + t].copy()
                size = size_label((H, W))
                matcher = kernels.TemplateMatcher(tpl, shape)
                params = {"template": t, "channels": channels, "dtype": "uint8", "method": matcher.method}
                pbatch = {**params, "batch": BATCH}
                if channels == 1:
                    ref_fn, ref_src = (lambda: _cv2_gray(img, tpl)), cv2.matchTemplate
                else:
                    ref_fn, ref_src = (lambda: _cv2_rgb_mean(img, tpl)), _cv2_rgb_mean

                def rec(kernel, impl, timing, items, prm, source):
                    out.append(record(SUITE, kernel, impl, size, timing, items, "frames/s", params=dict(prm),
                                      pixels=H * W, source=source))

                if kernel_wanted("TemplateMatcher"):
                    rec("TemplateMatcher", "taichi", time_call(lambda: matcher.surface(img), repeats=repeats, min_time=min_time),
                        1, params, kernels.TemplateMatcher)
                    if not quick:
                        rec("TemplateMatcher", "taichi", time_call(lambda: matcher.surface(batch), repeats=repeats, min_time=min_time),
                            BATCH, pbatch, kernels.TemplateMatcher)
                if kernel_wanted("match_template"):
                    rec("match_template", "taichi", time_call(lambda: kernels.match_template(img, tpl),
                                                              repeats=repeats, min_time=min_time), 1, params, kernels.match_template)
                if references_wanted():
                    cv = time_call(ref_fn, repeats=repeats, min_time=min_time, sync=False)
                    # one measurement, recorded beside each of our kernels (the same work per frame)
                    rec("match_template", "opencv", cv, 1, params, ref_src)
                    rec("TemplateMatcher", "opencv", cv, 1, params, ref_src)
                    if not quick:
                        ref_one = _cv2_gray if channels == 1 else _cv2_rgb_mean
                        cvb = time_call(lambda: [ref_one(f, tpl) for f in batch], repeats=repeats, min_time=min_time, sync=False)
                        rec("TemplateMatcher", "opencv", cvb, BATCH, pbatch, ref_src)
                    if channels == 3 and not quick:
                        pooled = time_call(lambda: cv2.matchTemplate(img, tpl, cv2.TM_CCOEFF_NORMED),
                                           repeats=repeats, min_time=min_time, sync=False)
                        rec("match_template", "opencv-pooled", pooled, 1,
                            {**params, "note": "OpenCV's own 3-channel score (pooled, not the channel mean)"},
                            cv2.matchTemplate)
    return out


def plot_records(rows, path, title=""):
    """The suite's figure: each configuration's speed relative to OpenCV (OpenCV's time over ours,
    > 1 faster), bars per template size, one panel per frame size; gray and RGB, one frame per
    call, batches of 8 and ``match_template`` (template prepared on every call). The harness draws
    it instead of its generic throughput plot (``plot_run``). Returns ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def ms(r):
        return r["ms_per_item"]

    ours = [r for r in rows if r["impl"] == "taichi"]
    sizes = list(dict.fromkeys(r["size"] for r in ours))
    series = [("TemplateMatcher", None, "TemplateMatcher, one frame"), ("TemplateMatcher", BATCH, f"batch of {BATCH}"),
              ("match_template", None, "match_template (one-shot)")]
    fig, axes = plt.subplots(1, len(sizes), figsize=(6.0 * len(sizes), 4.2), squeeze=False)
    for ax, size in zip(axes.flat, sizes):
        labels, x = [], 0
        xt, xl = [], []
        for channels in (1, 3):
            tpls = sorted({r["params"]["template"] for r in ours if r["size"] == size and r["params"]["channels"] == channels})
            for t in tpls:
                for i, (kernel, batch, name) in enumerate(series):
                    def pick(impl):
                        for r in rows:
                            p = r["params"]
                            if (r["kernel"] == kernel and r["impl"] == impl and r["size"] == size
                                    and p["channels"] == channels and p["template"] == t and p.get("batch") == batch):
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
        ax.set_xticks(xt)
        ax.set_xticklabels(xl, fontsize=7)
        ax.set_ylabel("OpenCV time / ours (> 1: faster)")
        ax.set_title(f"correlation {size}: template size", fontsize=10)
        ax.grid(True, axis="y", alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
