"""Throughput plots of a run: one PNG per suite, log-log throughput against pixels per frame."""

from __future__ import annotations

import importlib
import json
from pathlib import Path

from vibrotrack.bench.records import is_reference
from vibrotrack.bench.report import PAPER_TABLE1, arch_ranks, telling_keys, telling_params, impl_label, is_stand_in, flat_records


#: Panel size and the margins around panels, in inches (:func:`_place_panels`).
PANEL_W, PANEL_H = 5.2, 4.0
MARGINS_IN = {"left": 0.75, "right": 0.15, "bottom": 0.55, "top_line": 0.16, "top": 0.45, "between_cols": 0.8,
              "between_rows": 0.85}


def _figure_size(nrow, ncol, title_lines):
    """``(width, height)`` in inches of a grid of ``PANEL_W x PANEL_H`` panels and its margins."""
    m = MARGINS_IN
    return (PANEL_W * ncol + m["left"] + m["right"] + (ncol - 1) * m["between_cols"],
            PANEL_H * nrow + m["bottom"] + m["top"] + m["top_line"] * title_lines + (nrow - 1) * m["between_rows"])


def _place_panels(fig, nrow, ncol, title_lines):
    """Fixed margins for a grid of panels (:func:`_figure_size`): room for the tick labels and axis
    labels at the left and bottom of each panel, its title above it and ``title_lines`` lines of the
    figure's title. Matplotlib's tight layout measures every tick label of every log axis to find the
    same room."""
    m = MARGINS_IN
    w, h = fig.get_size_inches()
    top = m["top"] + m["top_line"] * title_lines
    # wspace and hspace are fractions of a panel's width and height
    fig.subplots_adjust(left=m["left"] / w, right=1 - m["right"] / w, bottom=m["bottom"] / h, top=1 - top / h,
                        wspace=m["between_cols"] / PANEL_W, hspace=m["between_rows"] / PANEL_H)


def _plain_log_formatter():
    """A log axis's tick labels as plain text with SI suffixes (``300``, ``20k``, ``1M``) instead of
    mathtext powers of ten: parsing mathtext took ~1.4 of a run's ~5 s of plots. Decades are
    labelled; over less than a decade some or all minor ticks too (matplotlib's own thresholds)."""
    import matplotlib.ticker

    class PlainLogFormatter(matplotlib.ticker.LogFormatter):
        def _num_to_string(self, x, vmin, vmax):
            # as many decimals as the axis's span needs to tell its ticks apart (LogFormatter's rule)
            for scale, suffix in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
                if x >= scale:
                    return self._pprint_val(x / scale, (vmax - vmin) / scale) + suffix
            return self._pprint_val(x, vmax - vmin)

    return PlainLogFormatter()


def _suite_module(suite):
    """``vibrotrack.bench.<suite>`` where its source defines a suite-specific figure
    (``plot_records``), else None: the others are not imported (the vibration suite's import of
    ``scipy.signal`` alone takes ~1.3 s), as the harness finds suites by their source."""
    from vibrotrack.bench.runner import defines, suite_source

    if not defines(suite_source(suite), "plot_records"):
        return None
    try:
        return importlib.import_module(f"vibrotrack.bench.{suite}")
    except ImportError:
        return None


def plot_run(run_doc, plot_dir):
    """One log-log PNG per suite: throughput against pixels, a line per backend/impl and per reference.

    References are drawn once per reference (as measured in the first backend's process), ours once
    per backend. Records without a pixel count are left out. Returns the paths written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows_all = [r for r in flat_records(run_doc) if r.get("pixels") and r.get("throughput")]
    written = []
    plot_dir = Path(plot_dir)
    for suite in run_doc["suites"]:
        rows = [r for r in rows_all if r["suite"] == suite]
        if not rows:
            continue
        title = ("quick configuration — " if run_doc.get("quick") else "") + run_doc["created"]
        custom = getattr(_suite_module(suite), "plot_records", None)
        if custom is not None:  # the suite draws its own figure, from its first backend's records
            first = min(arch_ranks(run_doc).items(), key=lambda kv: kv[1])[0]
            plot_dir.mkdir(parents=True, exist_ok=True)
            written.append(custom([r for r in rows if r["arch"] == first], plot_dir / f"{suite}.png", title))
            continue
        dkeys = telling_keys(rows)
        kernels_order = list(dict.fromkeys(r["kernel"] for r in rows))
        ncol = min(3, len(kernels_order))
        nrow = -(-len(kernels_order) // ncol)
        if any(is_stand_in(r) for r in rows):
            title += "\n† the NumPy/SciPy twin standing in under the kernel's public name"
        fig, axes = plt.subplots(nrow, ncol, squeeze=False, figsize=_figure_size(nrow, ncol, title.count("\n") + 1))
        for ax, kernel in zip(axes.flat, kernels_order):
            krows = [r for r in rows if r["kernel"] == kernel]
            ref_arch = next((a for a in arch_ranks(run_doc) if any(r["arch"] == a and is_reference(r["impl"])
                                                                for r in krows)), None)
            lines = {}
            for r in krows:
                if is_reference(r["impl"]) and r["arch"] != ref_arch:
                    continue
                dp = telling_params(r, dkeys)
                extra = "".join(f", {k}={json.loads(v)}" for k, v in dp)
                label = (f"{r['impl']} (reference, CPU){extra}" if is_reference(r["impl"])
                         else f"{impl_label(r)} on {r['arch']}{extra}")
                lines.setdefault((is_reference(r["impl"]), label), []).append((r["pixels"], r["throughput"]))
            for (ref, label), pts in sorted(lines.items()):
                pts.sort()
                ax.plot([p for p, _ in pts], [t for _, t in pts], "--" if ref else "-", marker="o" if not ref else "s",
                        ms=4, label=label)
            if suite == "vibration" and kernel == "VibrationFeature":
                ax.plot([s * s for s in PAPER_TABLE1["side"]], PAPER_TABLE1["frames_per_s"], ":", marker="^", ms=4,
                        color="gray", label=PAPER_TABLE1["label"])
            ax.set_xscale("log")
            ax.set_yscale("log")
            # minor ticks labelled where an axis spans less than a decade (one size, as in a quick run)
            for axis in (ax.xaxis, ax.yaxis):
                axis.set_major_formatter(_plain_log_formatter())
                axis.set_minor_formatter(_plain_log_formatter())
            ax.set_xlabel("pixels per frame")
            ax.set_ylabel(f"throughput ({krows[0]['unit']})")
            ax.set_title(f"{suite}: {kernel}", fontsize=10)
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=7)
        for ax in list(axes.flat)[len(kernels_order):]:
            ax.set_visible(False)
        fig.suptitle(title, fontsize=8, y=1 - 0.1 / fig.get_size_inches()[1], va="top")
        _place_panels(fig, nrow, ncol, title.count("\n") + 1)
        plot_dir.mkdir(parents=True, exist_ok=True)
        path = plot_dir / f"{suite}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written
