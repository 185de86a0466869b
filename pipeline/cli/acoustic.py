"""``vibrotrack acoustic``: acoustic images (power maps) from microphone-array signals.

Reads ``--signals`` (multichannel WAV, ``.npy`` ``(T*N, M)`` with ``--sample-rate``, Acoular's HDF5
time data ``.h5``, or a folder of the IIT dataset's ``A_%06d.dc`` frames) and ``--geometry``
(Acoular XML; ``64`` / ``128`` for the bundled arrays), beamforms one map per video frame
(``--fps``) onto a grid registered with the camera's pixels and writes ``--out maps.npy``
``(T, h, w)`` float32 (``--video`` also writes an overlay-free false-colour MP4 of the maps beside
it): see :func:`vibrotrack.pipeline.acoustic.folder.acoustic_to_folder`.
"""

from __future__ import annotations

from vibrotrack.pipeline.cli import add_arch_argument, pair, warnings_printed

__all__ = ["register", "run"]


def register(sub):
    p = sub.add_parser("acoustic", help="acoustic images from microphone-array signals (beamforming)",
                       description="Beamform microphone-array signals into one power map per video frame, "
                                   "on a grid registered with the camera's pixels.")
    p.add_argument("--signals", required=True, help="WAV, .npy (samples, mics), Acoular HDF5 time data (.h5/.hdf5) "
                                                    "or a folder of IIT A_*.dc frames")
    p.add_argument("--geometry", required=True,
                   help="microphone positions: Acoular XML file, or 64 (Acoular array_64) / 128 (IIT-like)")
    p.add_argument("--fps", type=float, required=True, help="maps (video frames) per second")
    p.add_argument("--sample-rate", type=float, default=None, help="Hz (required for .npy; WAV and .h5 have their own)")
    p.add_argument("--out", required=True, help="output maps, FILE.npy (T, h, w) float32")
    p.add_argument("--image-size", default="640x480", help="camera image WxH in pixels (default 640x480)")
    p.add_argument("--hfov", type=float, default=60.0, help="camera horizontal field of view, degrees (default 60)")
    p.add_argument("--camera-offset", default="0,0,0", help="camera centre in the array frame x,y,z metres")
    p.add_argument("--grid", default="60x80", help="acoustic grid HxW (default 60x80)")
    p.add_argument("--region", default=None, help="image rectangle x0,y0,x1,y1 the grid covers (default all)")
    p.add_argument("--distance", type=float, default=3.0, help="focus distance along the optical axis, m (default 3)")
    p.add_argument("--band", default=None, help="frequency band FMIN,FMAX in Hz (default all bins)")
    p.add_argument("--block-size", type=int, default=None, help="FFT block inside a frame (default the frame)")
    p.add_argument("--window", default="rectangular", help="rectangular, hanning, hamming, bartlett, blackman")
    p.add_argument("--steer", default="classic", help="classic, inverse, 'true level', 'true location'")
    p.add_argument("--keep-diagonal", action="store_true", help="keep the CSM diagonal (default: removed)")
    p.add_argument("--flip-y", action="store_true", help="negate the geometry's y (Acoular's y points up)")
    p.add_argument("--db", action="store_true", help="write levels in dB instead of squared pressure")
    p.add_argument("--video", action="store_true", help="also write FILE.mp4, the maps in false colour")
    p.add_argument("--reference", action="store_true", help="use the NumPy reference instead of the kernel")
    add_arch_argument(p)
    p.set_defaults(func=run)


def run(args):
    from vibrotrack.pipeline.acoustic.folder import acoustic_to_folder
    from vibrotrack.pipeline.errors import InputError

    region = None
    if args.region:
        try:
            region = tuple(float(v) for v in args.region.split(","))
        except ValueError:
            raise InputError(f"--region must be x0,y0,x1,y1; got {args.region!r}") from None
    with warnings_printed("acoustic"):
        res = acoustic_to_folder(
            args.signals, args.out, geometry=args.geometry, fps=args.fps, sample_rate=args.sample_rate,
            image_size=pair(args.image_size, "x", "--image-size", int), hfov=args.hfov,
            camera_offset=_pair3(args.camera_offset), grid=pair(args.grid, "x", "--grid", int), region=region,
            distance=args.distance, band=pair(args.band, ",", "--band", float) if args.band else None,
            block_size=args.block_size, window=args.window, steer=args.steer, keep_diagonal=args.keep_diagonal,
            flip_y=args.flip_y, db=args.db, video=args.video, reference=args.reference, arch=args.arch)
    T, h, w = res.maps.shape
    msg = f"vibrotrack acoustic: wrote {res.paths['maps']} ({T} maps {h}x{w}"
    if "video" in res.paths:
        msg += f"; {res.paths['video']}"
    print(msg + ")")
    return 0


def _pair3(text):
    from vibrotrack.pipeline.errors import InputError

    try:
        v = tuple(float(x) for x in str(text).split(","))
    except ValueError:
        v = ()
    if len(v) != 3:
        raise InputError(f"--camera-offset must be x,y,z in metres; got {text!r}")
    return v
