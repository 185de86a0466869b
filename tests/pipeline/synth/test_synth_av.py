"""Synthetic audio-visual sequences (the fusion paper analogues): files, registration, determinism, CLI."""

import json
import os

import numpy as np
import pytest

pytest.importorskip("acoular")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from vibrotrack.pipeline.cli import main  # noqa: E402
from vibrotrack.pipeline.errors import InputError  # noqa: E402
from vibrotrack.pipeline.io.boxes import read_boxes  # noqa: E402
from vibrotrack.pipeline.synth.av import make_av_sequence  # noqa: E402

SMALL = dict(quick=True, size=(160, 120), duration=0.5)


def _peaks_near_target(meta, maps, boxes):
    """Distance (video pixels) from each acoustic map's maximum to the target box's centre."""
    w, h = meta["video_size"]
    mh, mw = maps.shape[1:]
    ratio = meta["fps_visible"] / meta["fps_acoustic"]
    out = []
    for k, m in enumerate(maps):
        i = min(int(round(k * ratio)), len(boxes) - 1)
        y, x = np.unravel_index(np.argmax(m), m.shape)
        bx, by, bw, bh = boxes[i]
        out.append(np.hypot((x + 0.5) * w / mw - (bx + bw / 2), (y + 0.5) * h / mh - (by + bh / 2)))
    return np.array(out)


def test_drone_sequence_files_and_registration(tmp_path, arch):
    res = make_av_sequence("av-drone", tmp_path, seed=1, **SMALL)
    meta = json.loads((tmp_path / "meta.json").read_text())
    assert meta == res["meta"]
    vis = np.load(tmp_path / "visible.npy")
    maps = np.load(tmp_path / "acoustic.npy")
    sig = np.load(tmp_path / "signals.npy")
    boxes = read_boxes(tmp_path / "groundtruth.txt")
    assert vis.shape == (12, 120, 160, 3) and vis.dtype == np.uint8
    assert maps.shape == (6, 15, 20) and maps.dtype == np.float32 and np.isfinite(maps).all()
    assert sig.shape == (6 * 1024, 32) and meta["sample_rate"] == 12288.0
    assert boxes.shape == (12, 4)
    assert meta["fps_visible"] == 24.0 and meta["fps_acoustic"] == 12.0 and meta["seed"] == 1
    assert (tmp_path / "geometry.xml").is_file()
    # boxes inside the frame; the drone's look changes (box aspect varies as it pitches and yaws)
    assert (boxes[:, 0] >= 0).all() and (boxes[:, 0] + boxes[:, 2] <= 160).all()
    assert (boxes[:, 1] >= 0).all() and (boxes[:, 1] + boxes[:, 3] <= 120).all()
    # the maps register with the video: their maximum sits on the drone
    assert np.median(_peaks_near_target(meta, maps, boxes)) < 12.0
    # the target region of the video differs from frame to frame (rotation), beyond noise
    x, y, w, h = boxes[0].astype(int)
    assert np.abs(vis[0, y:y + h, x:x + w].astype(int) - vis[-1, y:y + h, x:x + w].astype(int)).mean() > 5


def test_same_seed_same_files_other_seed_differs(tmp_path, arch):
    tiny = {**SMALL, "duration": 0.25}
    a = make_av_sequence("av-speaker", tmp_path / "a", seed=7, **tiny)
    b = make_av_sequence("av-speaker", tmp_path / "b", seed=7, **tiny)
    c = make_av_sequence("av-speaker", tmp_path / "c", seed=8, **tiny)
    for name in ("visible", "signals", "acoustic"):
        np.testing.assert_array_equal(np.load(a["paths"][name]), np.load(b["paths"][name]))
    assert (tmp_path / "a" / "groundtruth.txt").read_text() == (tmp_path / "b" / "groundtruth.txt").read_text()
    assert not np.array_equal(np.load(a["paths"]["visible"])[0], np.load(c["paths"]["visible"])[0])
    assert a["meta"]["scene"]["people"] == 4


def test_cli_motorbike(tmp_path, arch, capsys):
    rc = main(["synth", "av-motorbike", "--out", str(tmp_path), "--quick", "--size", "160x120",
               "--duration", "0.5", "--map-shape", "12x16", "--arch", arch])
    assert rc == 0, capsys.readouterr().err
    meta = json.loads((tmp_path / "meta.json").read_text())
    assert meta["array"]["n_mics"] == 32 and meta["map_shape"] == [12, 16]
    assert np.load(tmp_path / "acoustic.npy").shape == (6, 12, 16)
    boxes = read_boxes(tmp_path / "groundtruth.txt")
    assert (boxes[:, 2] < 20).all()  # a small, far target


def test_iit_like_array(tmp_path, arch):
    res = make_av_sequence("av-drone", tmp_path, seed=2, array=128, quick=True, size=(160, 120), duration=0.25)
    assert res["meta"]["array"]["n_mics"] == 128
    assert np.load(tmp_path / "signals.npy").shape == (3 * 1024, 128)


@pytest.mark.arch_independent
def test_bad_kind_and_array(tmp_path):
    with pytest.raises(InputError, match="kind must be one of"):
        make_av_sequence("av-cat", tmp_path, quick=True)
    with pytest.raises(InputError, match="array must be 64, 128"):
        make_av_sequence("av-drone", tmp_path, quick=True, array="17")


@pytest.mark.parametrize("seed", [0, 4])
def test_speaker_is_in_view_in_the_first_frame(tmp_path, arch, seed):
    """A tracker starts on the first frame's box, so nobody may stand in front of the target there:
    below the target's head box lies its own (blue) shirt, not a nearer person's. Seeds 0 and 4 first
    drew walks with someone in front of the target's head at t = 0 (the olive-shirted person at seed 0)."""
    res = make_av_sequence("av-speaker", tmp_path, seed=seed, quick=True, size=(320, 240), duration=0.25)
    assert res["meta"]["scene"]["walks_redrawn"] >= 1
    vis = np.load(res["paths"]["visible"])
    x, y, w, h = read_boxes(tmp_path / "groundtruth.txt")[0]
    # the torso's centre is 0.45 m below the head's bottom; the head box is 0.23 m high
    u, v = int(round(x + w / 2)), int(round(y + h + 0.45 / 0.23 * h))
    colour = vis[0, v - 1:v + 2, u - 1:u + 2].reshape(-1, 3).mean(axis=0)
    shirts = np.array([(40, 80, 160), (160, 50, 50), (60, 130, 60), (120, 100, 40)], float)
    assert int(np.argmin(np.linalg.norm(shirts - colour, axis=1))) == 0, colour


@pytest.mark.parametrize("seed", [2, 3])
def test_motorbike_is_in_view_in_the_first_frame(tmp_path, arch, seed):
    """A tracker starts on the first frame's box, so no tree may hide the bike there: the box holds
    the rider's red. At 320 x 240, seeds 2 and 3 first drew trees whose canopy or trunk covered the
    whole bike at t = 0 (not one red pixel in the box)."""
    res = make_av_sequence("av-motorbike", tmp_path, seed=seed, quick=True, size=(320, 240), duration=0.25)
    assert res["meta"]["scene"]["trees_redrawn"] >= 1
    vis = np.load(res["paths"]["visible"]).astype(int)
    x, y, w, h = read_boxes(tmp_path / "groundtruth.txt")[0]
    box = vis[0, int(y):int(np.ceil(y + h)), int(x):int(np.ceil(x + w))]
    rider = (box[..., 0] - box[..., 1]) > 60  # (150, 30, 30) against green leaves and a brown trunk
    assert rider.sum() >= 5, rider.sum()
