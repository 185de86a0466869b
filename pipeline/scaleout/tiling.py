"""One recording split over Dask workers: spatial tiles of the vibration feature, and correlation
surfaces of many frames in parallel.

The vibration feature (docs/method.md §1) is independent per pixel: the band-pass state and both moving
windows belong to one pixel's time series. A frame can therefore be cut into rectangular tiles,
each tile streamed through its own :class:`vibrotrack.kernels.VibrationFeature` on any worker,
and the per-frame reductions combined afterwards:

* ``count`` and the integer coordinate sums ``sum x``, ``sum y`` add up over tiles (a tile's local
  sums are shifted by ``count * offset``);
* the inclusive box is the min / max of the tiles' boxes (tiles without a pixel left out);
* the centroid is ``sum x / count`` in float64, the same expression the one-process reduction
  uses (:func:`vibrotrack.kernels.reference.reduce_mask`).

Every step is integer arithmetic, so the combined result equals the one-process result bit for bit
when both read the recording in the same time chunks (the filter state is carried in float32
between chunks, so the chunk size is part of the computation: :func:`tiled_feature` takes the
same ``chunk`` as the localiser).

A tile's integer sums come from its :class:`~vibrotrack.kernels.FeatureResult`: ``sx``/``sy``
fields when the result carries them, else recovered from ``cx * count``. The recovery is exact:
``cx`` is the correctly rounded float64 quotient of an integer ``s < 2**50`` by ``count``, so
``rint(cx * count)`` is within 2**-2 of ``s``; the code checks both the bound and that the
recovered sum reproduces ``cx`` exactly, and raises rather than return an inexact result.

The correlation surfaces of a fixed template (docs/method.md §2.5, the paper's default) do not depend on the
tracker's state, so :func:`surfaces_parallel` computes them for blocks of frames on the workers;
the chaotic-movement gate and the fusion, which are sequential, run afterwards on the results.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from vibrotrack import kernels
from vibrotrack.kernels import FeatureResult
from vibrotrack.pipeline.errors import InputError
from vibrotrack.pipeline.fusion.trackers import FusionTracker
from vibrotrack.pipeline.io.sources import open_source
from vibrotrack.pipeline.scaleout.workers import check_client, worker_init
from vibrotrack.pipeline.vibration.localizer import LocalizationResult, VibrationLocalizer, chunk_table

__all__ = [
    "tile_grid",
    "TilePartial",
    "feature_tile",
    "combine_tiles",
    "tiled_feature",
    "locate_tiled",
    "surfaces_block",
    "surfaces_parallel",
    "track_parallel",
]

#: Bound below which a centroid times its count gives back the integer coordinate sum exactly.
_EXACT_SUM_BOUND = 2 ** 50


# --------------------------------------------------------------------------- tiles
def tile_grid(frame_shape, tiles):
    """Cut a frame into a grid of rectangular tiles.

    Parameters
    ----------
    frame_shape : (H, W)
    tiles : int or (ny, nx)
        An int ``n`` cuts the frame into ``n`` bands of whole rows (each tile keeps full rows,
        so every row is laid out in memory as in the whole frame); ``(ny, nx)`` cuts rows and
        columns. Sizes differ by at most one row / column (as :func:`numpy.array_split`).

    Returns
    -------
    list of (y0, y1, x0, x1)
        Half-open bounds, row-major order.
    """
    H, W = (int(s) for s in frame_shape)
    if isinstance(tiles, (int, np.integer)) and not isinstance(tiles, bool):
        ny, nx = int(tiles), 1
    elif isinstance(tiles, (tuple, list)) and len(tiles) == 2 and all(
            isinstance(t, (int, np.integer)) and not isinstance(t, bool) for t in tiles):
        ny, nx = int(tiles[0]), int(tiles[1])
    else:
        raise ValueError(f"tiles must be an int (row bands) or (ny, nx); got {tiles!r}")
    if ny < 1 or nx < 1 or ny > H or nx > W:
        raise ValueError(f"tiles {tiles!r} do not fit a frame of {H}x{W} (H x W): need 1 <= ny <= H, 1 <= nx <= W")
    ys = [int(a[0]) for a in np.array_split(np.arange(H), ny)] + [H]
    xs = [int(a[0]) for a in np.array_split(np.arange(W), nx)] + [W]
    return [(ys[i], ys[i + 1], xs[j], xs[j + 1]) for i in range(ny) for j in range(nx)]


@dataclass
class TilePartial:
    """Per-frame reductions of one tile, in whole-frame coordinates.

    Attributes
    ----------
    tile : (y0, y1, x0, x1)
    frame : ndarray (T,), int64
    valid : ndarray (T,), bool
    count, sx, sy : ndarray (T,), int64
        Vibration pixels and the integer sums of their columns / rows.
    x0, y0, x1, y1 : ndarray (T,), int64
        Inclusive box, -1 where ``count == 0``.
    warmup : int
    maps : dict
        ``{frame: {"K", "G", "ratio", "V"}}`` pieces of shape ``(y1-y0, x1-x0)``.
    """

    tile: tuple
    frame: np.ndarray
    valid: np.ndarray
    count: np.ndarray
    sx: np.ndarray
    sy: np.ndarray
    x0: np.ndarray
    y0: np.ndarray
    x1: np.ndarray
    y1: np.ndarray
    warmup: int
    maps: dict = field(default_factory=dict)


def _exact_sum(result, name, centroid, count, extent):
    """Integer coordinate sums of one chunk's result (see the module docstring)."""
    given = getattr(result, name, None)
    if given is not None:
        return np.asarray(given, dtype=np.int64)
    count = np.asarray(count, dtype=np.int64)
    if count.size and int(count.max()) * max(int(extent) - 1, 0) >= _EXACT_SUM_BOUND:
        raise ValueError(f"a tile of {extent} pixels along {name[1]} with {int(count.max())} vibration pixels "
                         "is too large to recover its coordinate sum exactly from the centroid; use more tiles")
    c = np.asarray(centroid, dtype=np.float64)
    has = count > 0
    s = np.where(has, np.rint(c * count), 0).astype(np.int64)
    back = np.where(has, s / np.maximum(count, 1), -1.0)
    if not np.array_equal(back, np.where(has, c, -1.0)):
        raise RuntimeError(f"FeatureResult.c{name[1]} is not the float64 quotient of an integer sum by count; "
                           "tiles cannot be combined exactly (the kernel should report integer sums)")
    return s


def _chunks_of(frames, tile, chunk, fps):
    """Yield ``(T, h, w)`` blocks of one tile, in time order, ``chunk`` frames at a time.

    Frames come through :func:`~vibrotrack.pipeline.io.sources.open_source` (arrays too), so they are
    converted exactly as the localiser converts them (colour to luminance, float64 to float32:
    both per pixel, so cutting the tile before or after converting gives the same values).
    """
    y0, y1, x0, x1 = tile
    with open_source(os.fspath(frames) if isinstance(frames, os.PathLike) else frames, fps=fps) as src:
        for ch in src.chunks(size=chunk):
            yield np.ascontiguousarray(ch.frames[:, y0:y1, x0:x1])


def feature_tile(frames, tile, sos, n0, nf, theta1, theta2, settle=None, chunk=256, maps=None,
                 fps=None, arch=None):
    """Stream one tile of a recording through :class:`~vibrotrack.kernels.VibrationFeature`.

    This is the task :func:`tiled_feature` maps over the workers; it can be submitted on its own.

    Parameters
    ----------
    frames : ndarray (T, H, W) or path
        The whole recording (a path is opened on the worker with
        :func:`vibrotrack.pipeline.io.sources.open_source`, which memory-maps ``.npy``), or an array
        of the tile's own size ``(T, y1-y0, x1-x0)``: the tile already cut out. (An array of the
        whole frame has the tile's size only when the tile is the whole frame.)
    tile : (y0, y1, x0, x1)
        From :func:`tile_grid`.
    sos, n0, nf, theta1, theta2, settle
        As :class:`~vibrotrack.kernels.VibrationFeature`.
    chunk : int
        Frames per ``process`` call (part of the result: see the module docstring).
    maps : iterable of int or "all", optional
        Frames whose maps to return (tile pieces).
    fps : float, optional
        For sources without a frame rate.
    arch : str, optional
        Taichi backend to initialise on the worker (default ``$VIBROTRACK_ARCH`` or ``cpu``).

    Returns
    -------
    TilePartial
    """
    worker_init(arch)
    y0, y1, x0, x1 = (int(v) for v in tile)
    h, w = y1 - y0, x1 - x0
    if not isinstance(frames, (str, os.PathLike)) and tuple(frames.shape[1:3]) == (h, w):
        local = (0, h, 0, w)  # an array already cut to the tile
    else:
        local = (y0, y1, x0, x1)
    feat = kernels.VibrationFeature(sos, (h, w), n0, nf, theta1, theta2, settle=settle)
    parts = {k: [] for k in ("frame", "valid", "count", "sx", "sy", "x0", "y0", "x1", "y1")}
    maps_out = {}
    for block in _chunks_of(frames, local, int(chunk), fps):
        res = feat.process(block, maps=maps)
        count = np.asarray(res.count, dtype=np.int64)
        has = count > 0
        parts["frame"].append(np.asarray(res.frame, dtype=np.int64))
        parts["valid"].append(np.asarray(res.valid, dtype=bool))
        parts["count"].append(count)
        parts["sx"].append(_exact_sum(res, "sx", res.cx, count, w) + count * x0)
        parts["sy"].append(_exact_sum(res, "sy", res.cy, count, h) + count * y0)
        for name, off in (("x0", x0), ("x1", x0), ("y0", y0), ("y1", y0)):
            parts[name].append(np.where(has, np.asarray(getattr(res, name), dtype=np.int64) + off, -1))
        maps_out.update(res.maps)
    cat = {k: (np.concatenate(v) if v else np.zeros(0, dtype=bool if k == "valid" else np.int64))
           for k, v in parts.items()}
    return TilePartial(tile=(y0, y1, x0, x1), warmup=int(feat.warmup), maps=maps_out, **cat)


def combine_tiles(partials, frame_shape):
    """Combine the tiles' reductions into the whole frame's :class:`~vibrotrack.kernels.FeatureResult`.

    Parameters
    ----------
    partials : list of TilePartial
        One per tile of a grid covering the frame exactly once.
    frame_shape : (H, W)

    Returns
    -------
    FeatureResult
        Equal, field for field, to one :class:`~vibrotrack.kernels.VibrationFeature` over the
        whole frame fed the same chunks (maps stitched from the tiles' pieces).
    """
    H, W = (int(s) for s in frame_shape)
    if not partials:
        raise ValueError("no tiles to combine")
    covered = np.zeros((H, W), dtype=np.int32)
    for p in partials:
        y0, y1, x0, x1 = p.tile
        covered[y0:y1, x0:x1] += 1
    if not (covered == 1).all():
        raise ValueError(f"the tiles do not cover the {H}x{W} frame exactly once")
    first = partials[0]
    for p in partials[1:]:
        if not (np.array_equal(p.frame, first.frame) and np.array_equal(p.valid, first.valid)):
            raise ValueError(f"tile {p.tile} saw other frames than tile {first.tile}; "
                             "all tiles must read the same recording")
    count = np.sum([p.count for p in partials], axis=0, dtype=np.int64)
    sx = np.sum([p.sx for p in partials], axis=0, dtype=np.int64)
    sy = np.sum([p.sy for p in partials], axis=0, dtype=np.int64)
    has = count > 0
    safe = np.maximum(count, 1)
    # the same float64 expression as the one-process reduction (reduce_mask)
    cx = np.where(has, sx / safe, -1.0)
    cy = np.where(has, sy / safe, -1.0)
    big = np.iinfo(np.int64).max

    def lo(name):
        v = np.min([np.where(p.count > 0, getattr(p, name), big) for p in partials], axis=0)
        return np.where(has, v, -1).astype(np.int32)

    def hi(name):
        v = np.max([np.where(p.count > 0, getattr(p, name), -1) for p in partials], axis=0)
        return np.where(has, v, -1).astype(np.int32)

    maps = {}
    for fr in sorted(set().union(*(p.maps.keys() for p in partials))):
        pieces = [(p.tile, p.maps[fr]) for p in partials if fr in p.maps]
        out = {}
        for key in pieces[0][1]:
            a = pieces[0][1][key]
            full = np.zeros((H, W), dtype=a.dtype)
            for (y0, y1, x0, x1), m in pieces:
                full[y0:y1, x0:x1] = m[key]
            out[key] = full
        maps[int(fr)] = out
    return FeatureResult(first.frame.copy(), count, cx, cy, lo("x0"), lo("y0"), hi("x1"), hi("y1"),
                         first.valid.copy(), maps)


def _frame_shape_of(frames, fps):
    if not isinstance(frames, (str, os.PathLike, np.ndarray)):
        raise TypeError(f"frames must be an array (T, H, W) or the path of a recording; got {type(frames).__name__}")
    with open_source(frames, fps=fps) as src:
        return tuple(int(s) for s in src.frame_shape)


def tiled_feature(frames, sos, n0, nf, theta1, theta2, *, tiles=2, settle=None, chunk=256, maps=None,
                  client=None, fps=None, arch=None):
    """The vibration feature of one recording, computed in spatial tiles (on Dask workers).

    Parameters
    ----------
    frames : ndarray (T, H, W) or path
        uint8, uint16, float32 (or float64) gray frames, (T, H, W, 3) uint8 RGB, or a recording
        :func:`~vibrotrack.pipeline.io.sources.open_source` reads. A path is opened by each worker
        (the workers must see the same file system); an array's tiles are scattered to them.
    sos, n0, nf, theta1, theta2, settle
        As :class:`~vibrotrack.kernels.VibrationFeature`.
    tiles : int or (ny, nx)
        See :func:`tile_grid`; one task per tile.
    chunk : int
        Frames per ``process`` call (use the localiser's chunk to match its result bit for bit).
    maps : iterable of int or "all", optional
        Frames whose ``K``, ``G``, ``ratio``, ``V`` maps to return (stitched).
    client : distributed.Client, optional
        Where to run the tiles; ``None`` runs them one after another in this process.
    fps : float, optional
        Frame rate for sources that have none.
    arch : str, optional
        Backend the workers initialise (default: theirs, ``$VIBROTRACK_ARCH`` or ``cpu``).

    Returns
    -------
    FeatureResult
        Bit-for-bit equal to ``VibrationFeature(...).process`` over the whole frame, fed the same
        chunks.
    """
    frame_shape = _frame_shape_of(frames, fps)
    grid = tile_grid(frame_shape, tiles)
    args = (sos, n0, nf, theta1, theta2, settle, int(chunk), maps, fps, arch)
    if client is None:
        partials = [feature_tile(frames, t, *args) for t in grid]
        return combine_tiles(partials, frame_shape)
    check_client(client)
    futures = []
    for t in grid:
        if isinstance(frames, (str, os.PathLike)):
            data = os.fspath(frames)
        else:
            y0, y1, x0, x1 = t
            data = client.scatter(np.ascontiguousarray(frames[:, y0:y1, x0:x1]), hash=False)
        futures.append(client.submit(feature_tile, data, t, *args, pure=False,
                                     key=f"vibrotrack-tile-{t[0]}-{t[1]}-{t[2]}-{t[3]}-{os.urandom(4).hex()}"))
    partials = client.gather(futures)
    return combine_tiles(partials, frame_shape)


# --------------------------------------------------------------------------- correlation surfaces
def surfaces_block(frames, template, region=None, keep_surfaces=True, arch=None):
    """Correlation surfaces and their statistics for a block of frames (one task).

    Parameters
    ----------
    frames : ndarray (T, H, W) or (T, H, W, 3), or one image (H, W) / (H, W, 3)
    template : ndarray (h, w) or (h, w, 3)
    region : (x, y, w, h), optional
        As :func:`vibrotrack.kernels.surface_stats`.
    keep_surfaces : bool
        Return the surfaces too (else ``None``: only the statistics travel back).
    arch : str, optional

    Returns
    -------
    surfaces : ndarray (T, H-h+1, W-w+1) float32 or None
    stats : SurfaceStats
        Arrays ``(T,)``.
    """
    worker_init(arch)
    frames = np.asarray(frames)
    template = np.asarray(template)
    single = frames.ndim == template.ndim
    matcher = kernels.TemplateMatcher(template, frames.shape if single else frames.shape[1:])
    surf, stats = matcher.stats(frames, region=region)
    return (np.asarray(surf) if keep_surfaces else None), stats


def _concat_stats(stats_list):
    first = stats_list[0]
    fields = {f.name: np.concatenate([np.atleast_1d(np.asarray(getattr(s, f.name))) for s in stats_list])
              for f in dataclasses.fields(first)}
    return type(first)(**fields)


def surfaces_parallel(frames, template, *, region=None, block=32, keep_surfaces=True, client=None, arch=None):
    """Correlation surfaces of many frames against one fixed template, blocks of frames in parallel.

    The surfaces of a fixed template do not depend on the tracker's state, so they can be computed
    in any order; the sequential gate and fusion (:mod:`vibrotrack.pipeline.fusion.trackers`) then run
    on the returned statistics and surfaces.

    Parameters
    ----------
    frames : ndarray (T, H, W) or (T, H, W, 3)
        uint8, uint16 or float32 (as :class:`~vibrotrack.kernels.TemplateMatcher`).
    template : ndarray (h, w) or (h, w, 3)
    region : (x, y, w, h), optional
        Restricts max/argmax, as :func:`~vibrotrack.kernels.surface_stats`.
    block : int
        Frames per task.
    keep_surfaces : bool
        Bring the surfaces back (``T * (H-h+1) * (W-w+1) * 4`` bytes) or only the statistics.
    client : distributed.Client, optional
        ``None`` computes the blocks one after another here.
    arch : str, optional

    Returns
    -------
    surfaces : ndarray (T, H-h+1, W-w+1) float32 or None
    stats : SurfaceStats
        Arrays of length ``T``; equal to one ``TemplateMatcher.stats`` call over all frames.
    """
    frames = np.asarray(frames)
    if frames.ndim not in (3, 4) or frames.shape[0] < 1:
        raise ValueError(f"frames must be a non-empty batch (T, H, W) or (T, H, W, 3); got shape {frames.shape}")
    block = int(block)
    if block < 1:
        raise ValueError(f"block must be >= 1 frame; got {block}")
    starts = range(0, frames.shape[0], block)
    if client is None:
        outs = [surfaces_block(frames[s:s + block], template, region, keep_surfaces, arch) for s in starts]
    else:
        check_client(client)
        # hash=False: a fresh key per call (content keys race with the release of an earlier
        # identical scatter: "lost dependencies")
        tpl = client.scatter(np.asarray(template), broadcast=True, hash=False)
        futs = [client.submit(surfaces_block, client.scatter(np.ascontiguousarray(frames[s:s + block]), hash=False),
                              tpl, region, keep_surfaces, arch, pure=False) for s in starts]
        outs = client.gather(futs)
    surfaces = np.concatenate([o[0] for o in outs]) if keep_surfaces else None
    return surfaces, _concat_stats([o[1] for o in outs])


# --------------------------------------------------------------------------- tiled localiser
def locate_tiled(source, localizer=None, *, tiles=2, chunk=256, maps=None, client=None, arch=None,
                 **localizer_params):
    """:meth:`VibrationLocalizer.run <vibrotrack.pipeline.vibration.localizer.VibrationLocalizer.run>` in
    spatial tiles on Dask workers: the same :class:`~vibrotrack.pipeline.vibration.localizer.LocalizationResult`.

    Parameters
    ----------
    source : path or ndarray (T, H, W)
        A recording :func:`~vibrotrack.pipeline.io.sources.open_source` opens (a path is opened by
        every worker: they must see the same file system), or frames in memory.
    localizer : VibrationLocalizer, optional
        Its parameters are used; default ``VibrationLocalizer(**localizer_params)``.
    tiles : int or (ny, nx)
        See :func:`tile_grid`.
    chunk : int
        Frames per chunk, as ``run(chunk=)``; the table equals ``localizer.run(source, chunk=chunk)``
        bit for bit.
    maps : iterable of int, optional
        Frames whose ``I``, ``K``, ``G``, ``ratio``, ``V`` maps to keep.
    client : distributed.Client, optional
        ``None`` runs the tiles one after another in this process.

    Returns
    -------
    LocalizationResult
        ``elapsed_s`` is the wall time of the tiled feature (all workers), ``wall_s`` the whole call.
    """
    t_start = time.perf_counter()
    if localizer is None:
        localizer = VibrationLocalizer(**localizer_params)
    elif localizer_params:
        raise TypeError(f"give a localizer or its parameters, not both; got {sorted(localizer_params)}")
    want = None if maps is None else sorted({int(m) for m in maps})
    if want is not None and any(m < 0 for m in want):
        raise InputError(f"map frames must be >= 0; got {want}")
    with open_source(os.fspath(source) if isinstance(source, os.PathLike) else source, fps=localizer.fps) as src:
        frame_shape = tuple(int(s) for s in src.frame_shape)
        first_frame = np.array(src.read(0, 1)[0])
    localizer.feature(frame_shape)  # as run() leaves it: parameters() reports the warm-up
    t = time.perf_counter()
    res = tiled_feature(source, localizer.sos, localizer.n0, localizer.nf, localizer.theta1, localizer.theta2,
                        tiles=tiles, settle=localizer.settle, chunk=chunk, maps=want, client=client,
                        fps=localizer.fps, arch=arch)
    elapsed = time.perf_counter() - t
    table = chunk_table(res, np.asarray(res.frame, np.float64) / localizer.fps)
    maps_out = {}
    if res.maps:
        with open_source(os.fspath(source) if isinstance(source, os.PathLike) else source, fps=localizer.fps) as src:
            for m, mp in sorted(res.maps.items()):
                maps_out[int(m)] = {"I": np.array(src.read(m, m + 1)[0]), **mp}
    n = len(res.frame)
    result = LocalizationResult(table, maps_out, first_frame, frame_shape, elapsed, time.perf_counter() - t_start)
    if want is not None:
        result.maps_missing = [m for m in want if m >= n]
    return result


# --------------------------------------------------------------------------- parallel fusion tracking
def _matcher_dtype(a):
    """The dtype conversion the trackers apply to frames (uint8/uint16/float32 kept, bool to uint8,
    other numbers to float32)."""
    a = np.asarray(a)
    if a.dtype == np.bool_:
        return a.astype(np.uint8)
    if a.dtype not in (np.uint8, np.uint16, np.float32):
        return a.astype(np.float32)
    return a


class _Feed:
    """Surfaces of one modality computed ahead (on the workers), handed out in order."""

    def __init__(self, name, items):
        self.name = name
        self.items = list(items)  # (n_frames or None for a single image, future or result)
        self.pos = 0

    def take(self, image):
        n = None if image.ndim == self.shape_ndim else image.shape[0]
        if self.pos >= len(self.items):
            raise RuntimeError(f"{self.name}: the tracker asked for more frames than were prepared")
        want, item = self.items[self.pos]
        if want != n:
            raise RuntimeError(f"{self.name}: the tracker asked for {n or 1} frame(s) where {want or 1} were prepared")
        self.items[self.pos] = (want, None)  # release it
        self.pos += 1
        return item.result() if hasattr(item, "result") else item


class _PrefetchedMatcher:
    """Stands in for :class:`~vibrotrack.kernels.TemplateMatcher` inside the trackers."""

    def __init__(self, template, image_shape, registry):
        self.template = np.array(template)
        self.image_shape = tuple(image_shape)
        self.feed = None
        registry.append(self)

    def stats(self, image, region=None):
        if region is not None:
            raise RuntimeError("precomputed surfaces cannot answer a restricted search (search_radius)")
        if self.feed is None:
            raise RuntimeError("surfaces were not prepared for this tracker")
        surf, st = self.feed.take(np.asarray(image))
        return surf, st

    def surface(self, image):
        return self.stats(image)[0]


def track_parallel(frames, box, *, block=32, client=None, arch=None, **options):
    """Fusion tracking of in-memory streams with the correlation surfaces computed in parallel.

    Under the paper's fusion rule with a fixed template and a whole-frame search (its defaults) no
    surface depends on the tracker's state: every modality's surfaces are computed for blocks of frames on the Dask
    workers (:func:`surfaces_block`), and the sequential part — the chaotic-movement gate and the
    fusion of :class:`~vibrotrack.pipeline.fusion.trackers.FusionTracker` — runs here on the results,
    block after block as they arrive.

    Parameters
    ----------
    frames : mapping name -> ndarray (T, H, W[, 3])
        Pixel-aligned streams of one length (as ``FusionTracker`` takes; resample acoustic maps
        onto the video grid first).
    box : x, y, w, h
        Initial box in frame 0.
    block : int
        Frames per task (and per ``step_batch`` call).
    client : distributed.Client, optional
        ``None`` computes the surfaces here (same result).
    **options
        ``FusionTracker`` options; ``fusion`` is ``"paper"`` here (the adaptive rule searches around its
        motion prediction, so its surfaces depend on the track), and the options must keep the tracker
        batchable (``update="fixed"``, ``search_radius=None``, ``feedback=False``) and at full
        resolution (no ``scale`` other than 1).

    Returns
    -------
    list of FusionStep
        ``T`` steps, identical to ``tracker.start(frame 0)`` then ``tracker.step_batch`` over the
        rest in blocks of ``block`` frames.
    """
    if not isinstance(frames, Mapping) or not frames:
        raise ValueError("frames must be a non-empty mapping modality name -> (T, H, W[, 3]) stack")
    stacks = {n: _matcher_dtype(f) for n, f in frames.items()}
    lengths = {n: (s.shape[0] if s.ndim >= 3 else None) for n, s in stacks.items()}
    if len(set(lengths.values())) != 1 or None in lengths.values():
        raise ValueError(f"every stream must be a stack of frames of one length; got lengths {lengths}")
    T = next(iter(lengths.values()))
    block = int(block)
    if block < 1:
        raise ValueError(f"block must be >= 1 frame; got {block}")
    if "matcher" in options:
        raise TypeError("track_parallel computes the surfaces itself; do not pass matcher=")
    registry = []

    def factory(template, image_shape):
        return _PrefetchedMatcher(template, image_shape, registry)

    names = list(stacks)
    options = {"fusion": "paper", **options}
    tracker = FusionTracker({n: stacks[n][0] for n in names}, box, matcher=factory, **options)
    if not tracker.batchable:
        raise ValueError("parallel surfaces need the paper's fusion rule, a fixed template, a whole-frame search "
                         "and no feedback (fusion='paper', update='fixed', search_radius=None, feedback=False): "
                         "otherwise a surface depends on "
                         "the tracker's state and frames must be matched one after another")
    if len(registry) != len(names):  # pragma: no cover - FusionTracker builds one matcher per modality
        raise RuntimeError("unexpected number of matchers")
    starts = list(range(1, T, block))
    if client is not None:
        check_client(client)
    for name, m in zip(names, registry):
        st = stacks[name]
        if tuple(m.image_shape[:2]) != tuple(st.shape[1:3]):
            raise ValueError(f"track_parallel matches frames at their own size {st.shape[1:3]}; the {name} tracker "
                             f"works on {m.image_shape[:2]} (a scale option other than 1): use scale=1")
        jobs = [(None, st[0])] + [(len(st[s:s + block]), st[s:s + block]) for s in starts]
        items = []
        if client is None:
            items = [(n, surfaces_block(x, m.template, None, True, arch)) for n, x in jobs]
        else:
            tpl = client.scatter(m.template, broadcast=True, hash=False)
            for n, x in jobs:
                data = client.scatter(np.ascontiguousarray(x), hash=False)
                fut = client.submit(surfaces_block, data, tpl, None, True, arch, pure=False)
                items.append((n, fut))
        feed = _Feed(name, items)
        feed.shape_ndim = st.ndim - 1
        m.feed = feed
    steps = [tracker.start({n: stacks[n][0] for n in names})]
    for s in starts:
        steps += tracker.step_batch({n: stacks[n][s:s + block] for n in names})
    return steps
