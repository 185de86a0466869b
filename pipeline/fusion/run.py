"""Running trackers over a recording: the loop that the command line, Dask and the experiments share."""

from __future__ import annotations

import numpy as np

__all__ = ["track_streams"]


def track_streams(source, aligned, box, trackers, n_frames, chunk=32, on_frame=None, start=0):
    """Run trackers over a visible source and aligned map streams, in one pass.

    Parameters
    ----------
    source : Source
        Visible frames (``gray=False``).
    aligned : dict name -> AlignedStream
        Map streams indexed by the source's frame numbers.
    box : x, y, w, h
        Initial box, in frame ``start``.
    trackers : dict name -> (factory, uses)
        ``factory(first_frames) -> tracker``; ``uses``: the modality names it needs.
    n_frames : int
        Track frames ``start .. n_frames - 1``.
    on_frame : callable(index, frames_dict, {name: step}), optional
    start : int
        First tracked frame (the template's frame).

    Returns
    -------
    (dict name -> list of steps, times ``(n,)``)
    """
    from vibrotrack.pipeline.fusion.trackers import FusionTracker

    steps = {name: [] for name in trackers}
    live = {}
    times = []
    for ch in source.chunks(size=max(int(chunk), 1)):
        if ch.start >= n_frames:
            break
        end = min(ch.start + len(ch.frames), n_frames)
        lo = max(start - ch.start, 0)
        if ch.start + lo >= end:
            continue
        stacks = {"visible": ch.frames[lo:end - ch.start]}
        for nm, al in aligned.items():
            stacks[nm] = al.frames(ch.start + lo, end)
        k = end - ch.start - lo
        t = ch.times[lo:end - ch.start] if ch.times is not None else np.full(k, np.nan)
        times.extend(np.asarray(t, dtype=np.float64).tolist())
        first = 0
        if not live:
            f0 = {nm: s[0] for nm, s in stacks.items()}
            for name, (factory, uses) in trackers.items():
                live[name] = factory({u: f0[u] for u in uses})
                steps[name].append(live[name].start({u: f0[u] for u in uses}))
            if on_frame:
                on_frame(start, f0, {name: s[0] for name, s in steps.items()})
            first = 1
        if first >= k:
            continue
        per = {}
        for name, (factory, uses) in trackers.items():
            tr = live[name]
            if isinstance(tr, FusionTracker):
                per[name] = tr.step_batch({u: stacks[u][first:] for u in uses})
            else:
                per[name] = [tr.step({u: stacks[u][i] for u in uses}) for i in range(first, k)]
            steps[name].extend(per[name])
        if on_frame:
            for j, i in enumerate(range(first, k)):
                on_frame(ch.start + lo + i, {nm: s[i] for nm, s in stacks.items()},
                         {name: per[name][j] for name in per})
    return steps, np.asarray(times)
