"""Maps (acoustic or vibration) aligned with a video: its pixel grid and its frame times.

:class:`AlignedStream` resamples a :class:`~vibrotrack.pipeline.io.maps.MapStream` onto the video's
pixel grid (bilinear, ``cv2.resize``) and frame times (linear interpolation between the two map
frames around each video time by default; ``nearest`` or ``previous`` on request), one video frame
at a time so that long videos never need the upsampled stack in memory. :func:`vibration_maps`
turns a high-frame-rate recording into such maps through the vibration localiser.

Alignment in time: with both frame rates known, acoustic frame ``k`` is at ``k / fps_acoustic``
and video frame ``j`` at ``j / fps_video``; without them the two streams must have the same number
of frames (taken one to one). A video that outlasts the acoustic stream by more than one acoustic
frame period cannot be aligned (error). In space: the map's aspect ratio must match the video's
within 2% (the acoustic camera's grid spans the optical field of view); ``stretch=True`` accepts a
different one.
"""

from __future__ import annotations

import numpy as np

from vibrotrack.pipeline.errors import InputError
from vibrotrack.pipeline.io.maps import MapStream

__all__ = ["AlignedStream", "vibration_maps", "VIBRATION_MAPS", "TIME_INTERPOLATIONS"]

TIME_INTERPOLATIONS = ("linear", "nearest", "previous")
_ASPECT_RTOL = 0.02


VIBRATION_MAPS = ("ratio", "G", "K", "V")


def vibration_maps(source, localizer, which="ratio", chunk=256, n_frames=None):
    """The localiser's per-pixel vibration map of every frame, as a :class:`MapStream`.

    Parameters
    ----------
    source : path, Source or ndarray ``(T, H, W)``
        High-frame-rate frames (opened gray, with the localiser's ``fps`` where they have none).
    localizer : vibrotrack.pipeline.vibration.localizer.VibrationLocalizer
    which : {"ratio", "G", "K", "V"}
        ``ratio`` = ``G/K`` (default), the amplitudes ``G`` or ``K``, or the binary ``V``.
        Warm-up frames (see the localiser) give maps of zeros for ``V``.
    chunk : int
    n_frames : int, optional
        Stop after this many frames.

    Returns
    -------
    MapStream
        ``(T, H, W)`` float32 at the localiser's ``fps`` (memory: ``T * H * W * 4`` bytes).
    """
    from vibrotrack.pipeline.io.sources import Source, open_source

    if which not in VIBRATION_MAPS:
        raise ValueError(f"which must be one of {', '.join(VIBRATION_MAPS)}; got {which!r}")
    own = not isinstance(source, Source)
    src = open_source(source, fps=localizer.fps, gray=True) if own else source
    try:
        feat = localizer.feature(src.frame_shape)
        out = []
        for ch in src.chunks(size=int(chunk)):
            if n_frames is not None and ch.start >= n_frames:
                break
            res = feat.process(ch.frames, maps="all")
            out.extend(np.asarray(res.maps[int(i)][which], dtype=np.float32) for i in res.frame)
        if n_frames is not None:
            out = out[:int(n_frames)]
    finally:
        if own:
            src.close()
    if not out:
        raise InputError("no frames to compute vibration maps from")
    return MapStream(np.stack(out), float(localizer.fps), str(getattr(src, "path", "<frames>")), "vibration")


class AlignedStream:
    """Maps resampled onto a video's pixel grid and frame times, produced frame by frame.

    Parameters
    ----------
    stream : MapStream
    frame_shape : (H, W)
        The video's pixel grid.
    n_frames : int
        Number of video frames.
    fps : float, optional
        The video's frame rate.
    interp : {"linear", "nearest", "previous"}
        Interpolation in time.
    stretch : bool
        Accept a map aspect ratio different from the video's.
    name : str
        For messages.

    Raises
    ------
    InputError
        The streams cannot be aligned (aspect ratio, or lengths without frame rates, or an acoustic
        stream shorter than the video).
    """

    def __init__(self, stream, frame_shape, n_frames, fps=None, *, interp="linear", stretch=False, name="acoustic"):
        if interp not in TIME_INTERPOLATIONS:
            raise ValueError(f"interp must be one of {', '.join(TIME_INTERPOLATIONS)}; got {interp!r}")
        self.stream = stream
        self.name = name
        self.interp = interp
        H, W = int(frame_shape[0]), int(frame_shape[1])
        h, w = stream.shape
        self.frame_shape = (H, W)
        if not stretch and abs((h / w) / (H / W) - 1.0) > _ASPECT_RTOL:
            raise InputError(
                f"{name} maps ({w}x{h}, {stream.path}) cannot be aligned with the {W}x{H} video: aspect ratios "
                f"{w / h:.3f} and {W / H:.3f} differ (pass stretch to resample anyway)")
        n_frames = int(n_frames)
        Ta = stream.n_frames
        if stream.fps is not None and fps is not None:
            pos = np.arange(n_frames) * (stream.fps / float(fps))
            # a video that runs past the last map by more than one map period has nothing to align with
            if n_frames and pos[-1] > Ta:
                raise InputError(
                    f"{name} stream ({Ta} maps at {stream.fps:g} fps = {Ta / stream.fps:.3f} s, {stream.path}) is "
                    f"shorter than the video ({n_frames} frames at {fps:g} fps = {n_frames / fps:.3f} s); "
                    "limit the frames tracked or check the frame rates")
        elif Ta == n_frames:
            pos = np.arange(n_frames, dtype=np.float64)
        else:
            raise InputError(
                f"{name} stream has {Ta} maps and the video {n_frames} frames, and without both frame rates "
                f"(video {fps}, {name} {stream.fps}) they cannot be aligned in time; give the frame rates")
        self.positions = np.clip(pos, 0.0, Ta - 1)
        self.n_frames = n_frames
        self._cache = {}

    def _upsample(self, small, out=None):
        import cv2

        H, W = self.frame_shape
        if out is None:
            out = np.empty((H, W), np.float32)
        if small.shape == (H, W):
            out[...] = small
            return out
        return cv2.resize(small, (W, H), dst=out, interpolation=cv2.INTER_LINEAR)

    def frame(self, i, out=None):
        """The map for video frame ``i``, ``(H, W)`` float32 (written into ``out`` if given)."""
        if not 0 <= i < self.n_frames:
            raise IndexError(f"frame {i} out of range 0..{self.n_frames - 1}")
        u = float(self.positions[i])
        maps = self.stream.maps
        if self.interp == "nearest":
            small = np.asarray(maps[int(np.floor(u + 0.5))], dtype=np.float32)
        elif self.interp == "previous":
            small = np.asarray(maps[int(np.floor(u + 1e-9))], dtype=np.float32)
        else:
            k = int(np.floor(u))
            a = u - k
            if a < 1e-9 or k + 1 >= maps.shape[0]:
                small = np.asarray(maps[k], dtype=np.float32)
            else:
                small = ((1 - a) * maps[k] + a * maps[k + 1]).astype(np.float32)
        return self._upsample(np.ascontiguousarray(small), out)

    def frames(self, start, stop):
        """Maps for video frames ``start..stop-1``, ``(n, H, W)`` float32."""
        out = np.empty((max(stop - start, 0), *self.frame_shape), np.float32)
        for j, i in enumerate(range(start, stop)):
            self.frame(i, out[j])
        return out
