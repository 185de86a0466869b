"""`vibrotrack track` end to end on a tiny synthetic audio-visual sequence, and its bad inputs."""

import csv
import json

import numpy as np
import pytest
from scenes import drifting_flicker

from vibrotrack.pipeline.cli import main
from vibrotrack.pipeline.io.boxes import read_boxes

T, H, W, BW, BH = 12, 48, 64, 10, 8


@pytest.fixture(scope="module")
def seq(tmp_path_factory):
    """visible.npy (T,H,W,3) uint8 at 24 fps, acoustic.npy (T/2, 12, 16) at 12 fps, groundtruth.txt."""
    d = tmp_path_factory.mktemp("seq")
    r = np.random.default_rng(0)
    tex = r.integers(60, 255, (BH, BW, 3)).astype(np.uint8)
    vis = r.integers(0, 20, (T, H, W, 3)).astype(np.uint8)
    gt = []
    for t in range(T):
        x, y = 6 + 2 * t, 12
        vis[t, y:y + BH, x:x + BW] = tex
        if t in (6, 7, 8):
            vis[t, y:y + BH, x:x + BW] = 120  # occluded in the visible
            vis[t, 32:32 + BH, 46:46 + BW] = tex  # ... and a look-alike far away
        gt.append((x, y, BW, BH))
    yy, xx = np.mgrid[:12, :16]
    ac = np.zeros((T // 2, 12, 16), np.float32)
    for k in range(T // 2):
        t = 2 * k
        cx, cy = (6 + 2 * t + BW / 2) / 4 - 0.5, (12 + BH / 2) / 4 - 0.5
        ac[k] = np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * 0.8 ** 2)) + 0.01 * r.random((12, 16))
    np.save(d / "visible.npy", vis)
    np.save(d / "acoustic.npy", ac)
    np.savetxt(d / "groundtruth.txt", np.array(gt), fmt="%d", delimiter=",")
    return d


def _track(seq, out, *extra):
    return main(["track", "--visible", str(seq / "visible.npy"), "--audio", str(seq / "acoustic.npy"), "--fps", "24",
                 "--audio-fps", "12", "--init", "6,12,10,8", "--out", str(out), *extra])


def test_track_fusion_outputs(seq, tmp_path, capsys):
    out = tmp_path / "out"
    rc = _track(seq, out, "--groundtruth", str(seq / "groundtruth.txt"), "--figures", "--video", "--compare", "vtm")
    assert rc == 0, capsys.readouterr().err
    boxes = read_boxes(out / "boxes.txt")
    assert boxes.shape == (T, 4)
    np.testing.assert_array_equal(boxes[0], [6, 12, 10, 8])
    with open(out / "frames.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == T
    for col in ("x", "y", "w", "h", "time", "visible_score", "visible_std", "visible_gated", "visible_weight",
                "acoustic_peak_score", "acoustic_weight"):
        assert col in rows[0]
    for r in rows:
        assert float(r["visible_weight"]) + float(r["acoustic_weight"]) == pytest.approx(1.0, abs=2e-6)
    assert [int(rows[t]["visible_gated"]) for t in (6, 7, 8)] == [1, 1, 1]
    rep = json.loads((out / "metrics.json").read_text())
    assert rep["tracker"] == "fusion" and rep["frames"] == T
    m = rep["metrics"]
    assert set(m) >= {"rspev", "pv", "rv", "fmv", "success_auc", "precision_20px", "success_curve"}
    assert len(m["success_curve"]) == 21
    assert m["rspev"] < 2.0 and m["fmv"] > 0.8  # the acoustic map carries it through the occlusion
    assert rep["others"]["vtm"]["rspev"] > m["rspev"]
    assert "visible alone" in rep["others"] and "acoustic alone" in rep["others"]
    for name in ("weights.png", "error_per_frame.png", "fmv_per_frame.png", "success.png", "precision.png",
                 "overlay.mp4", "boxes_vtm.txt"):
        assert (out / name).stat().st_size > 0, name
    assert "tracked 12 frames" in capsys.readouterr().out
    # the default rule is the adaptive one, and frames.csv says why it weighted as it did
    assert rep["fusion"] == "adaptive"
    from vibrotrack.pipeline.fusion.adaptive import TERMS

    assert {r["mode"] for r in rows} <= {"initial", "fused", "winner", "coast", "reacquired"}
    assert rows[0]["mode"] == "initial" and float(rows[0]["box_scale"]) == 1.0
    assert all(r["rival"] in ("", "acoustic") and 0.0 <= float(r["rival_evidence"]) < 1.0 for r in rows)
    for r in rows[1:]:
        for mod in ("visible", "acoustic"):
            terms = [float(r[f"{mod}_{k}"]) for k in TERMS]
            assert all(0.0 <= v <= 1.0 for v in terms)
            assert float(r[f"{mod}_confidence"]) == pytest.approx(np.prod(terms), abs=1e-3)
        assert r["visible_snr_db"] == "" and r["acoustic_snr_db"] != ""  # a level map has a contrast
        assert abs(float(r["prediction_x"]) - float(r["x"])) < 10


def test_track_paper_rule_writes_the_paper_columns_only(seq, tmp_path):
    out = tmp_path / "paper"
    assert _track(seq, out, "--fusion", "paper", "--groundtruth", str(seq / "groundtruth.txt")) == 0
    with open(out / "frames.csv") as f:
        head = next(csv.reader(f))
    per = ("x", "y", "w", "h", "score", "peak_x", "peak_y", "peak_score", "std", "gated", "weight")
    assert head == ["frame", "time", "x", "y", "w", "h", "score", *(f"{m}_{c}" for m in ("visible", "acoustic")
                                                                    for c in per)]
    assert json.loads((out / "metrics.json").read_text())["fusion"] == "paper"


def test_track_paper_options_under_the_adaptive_rule(seq, tmp_path, capsys):
    assert _track(seq, tmp_path / "a", "--no-gate") == 2
    err = capsys.readouterr().err
    assert "gate" in err and "paper" in err and len(err.strip().splitlines()) == 1
    assert _track(seq, tmp_path / "b", "--feedback", "--compare", "vtm") == 2  # feedback: the paper rule only
    assert "feedback" in capsys.readouterr().err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
    # vtm uses the gate option, so it is not ignored
    assert _track(seq, tmp_path / "c", "--no-gate", "--compare", "vtm") == 0
    assert _track(seq, tmp_path / "d", "--no-gate", "--fusion", "paper") == 0


@pytest.mark.arch_independent
@pytest.mark.parametrize("tracker", ["vpf", "camshift"])
def test_track_baselines(seq, tmp_path, tracker):
    out = tmp_path / tracker
    assert main(["track", "--visible", str(seq / "visible.npy"), "--init", "6,12,10,8", "--tracker", tracker,
                 "--out", str(out), "--frames", "5"]) == 0
    assert read_boxes(out / "boxes.txt").shape == (5, 4)
    with open(out / "frames.csv") as f:
        assert next(csv.reader(f)) == ["frame", "time", "x", "y", "w", "h", "score"]


@pytest.mark.arch_independent
def test_track_acoustic_only_modality(seq, tmp_path):
    out = tmp_path / "ac"
    assert _track(seq, out, "--modalities", "acoustic", "--groundtruth", str(seq / "groundtruth.txt")) == 0
    rep = json.loads((out / "metrics.json").read_text())
    assert rep["modalities"] == ["acoustic"] and rep["metrics"]["rspev"] < 2.0


def _bad(capsys, argv, msg):
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and err.startswith("vibrotrack track: error:"), err
    assert msg in err, err


@pytest.mark.arch_independent
@pytest.mark.parametrize("init, msg", [("6,12,0,8", "empty"), ("200,200,10,8", "outside"), ("1,2,3", "four numbers"),
                                       ("a,b,c,d", "four numbers")])
def test_bad_init(seq, tmp_path, capsys, init, msg):
    _bad(capsys, ["track", "--visible", str(seq / "visible.npy"), "--init", init, "--out", str(tmp_path / "o")], msg)


@pytest.mark.arch_independent
def test_bad_inputs(seq, tmp_path, capsys):
    vis = str(seq / "visible.npy")
    base = ["track", "--visible", vis, "--init", "6,12,10,8", "--out", str(tmp_path / "o")]
    _bad(capsys, ["track", "--visible", str(tmp_path / "nope.npy"), "--init", "6,12,10,8", "--out",
                  str(tmp_path / "o")], "nope.npy")
    (tmp_path / "broken.npy").write_bytes(b"garbage")
    _bad(capsys, base + ["--audio", str(tmp_path / "broken.npy")], "broken.npy")
    _bad(capsys, base + ["--audio", str(tmp_path / "missing.npy")], "does not exist")
    np.save(tmp_path / "square.npy", np.ones((12, 16, 16), np.float32))
    _bad(capsys, base + ["--audio", str(tmp_path / "square.npy")], "cannot be aligned")
    # 6 maps against 12 frames and no frame rates: lengths cannot be aligned
    _bad(capsys, base + ["--audio", str(seq / "acoustic.npy")], "cannot be aligned in time")
    # acoustic stream too short for the video at the given rates
    _bad(capsys, base + ["--fps", "24", "--audio", str(seq / "acoustic.npy"), "--audio-fps", "48"], "shorter")
    np.savetxt(tmp_path / "short.txt", np.zeros((3, 4)), delimiter=",")
    _bad(capsys, base + ["--groundtruth", str(tmp_path / "short.txt")], "one box per frame")
    _bad(capsys, base + ["--tracker", "kcf" if "kcf" not in __import__(
        "vibrotrack.pipeline.fusion.baselines", fromlist=["x"]).available_trackers() else "nope"], "tracker")
    _bad(capsys, base + ["--vibration", str(tmp_path / "square.npy")], "cannot be aligned")
    _bad(capsys, base + ["--modalities", "acoustic"], "modalities")


def test_track_with_vibration_map_from_hfr_video(tmp_path):
    """Visible (gray HFR) + the localiser's G/K map as a second modality, tracking from frame 80."""
    frames = drifting_flicker(T=120)
    np.save(tmp_path / "hfr.npy", frames)
    out = tmp_path / "vib"
    x80 = 8 + 80 // 10
    assert main(["track", "--visible", str(tmp_path / "hfr.npy"), "--fps", "1000", "--vibration-f0", "100",
                 "--vibration-hw", "20", "--start", "80", "--init", f"{x80 - 2},7,10,10", "--out", str(out)]) == 0
    with open(out / "frames.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 40 and rows[0]["frame"] == "80" and "vibration_weight" in rows[0]
    x_true = 8 + 119 // 10 - 2
    assert abs(float(rows[-1]["vibration_x"]) - x_true) <= 1  # the map trails and blurs the motion a little
    assert abs(float(rows[-1]["visible_x"]) - x_true) <= 0.5  # the adaptive rule refines peaks to sub-pixel
    assert abs(float(rows[-1]["x"]) - x_true) <= 1
    assert read_boxes(out / "boxes.txt").shape == (40, 4)


def test_track_start_and_frames_align_groundtruth(seq, tmp_path):
    out = tmp_path / "st"
    assert _track(seq, out, "--groundtruth", str(seq / "groundtruth.txt"), "--start", "2", "--frames", "4") == 0
    # --init 6,12,10,8 is frame 0's box: given as frame 2's it is 4 px off the truth there (10,12)
    rep = json.loads((out / "metrics.json").read_text())
    assert rep["frames"] == 4 and rep["start"] == 2
    assert rep["metrics"]["frames_with_groundtruth"] == 4
    with open(out / "frames.csv") as f:
        assert [r["frame"] for r in csv.DictReader(f)] == ["2", "3", "4", "5"]
    np.testing.assert_array_equal(read_boxes(out / "boxes.txt")[0], [6, 12, 10, 8])


@pytest.mark.parametrize("fusion", ["paper", "adaptive"])
def test_track_scale_options(seq, tmp_path, fusion):
    out = tmp_path / "sc"
    assert _track(seq, out, "--groundtruth", str(seq / "groundtruth.txt"), "--audio-scale", "0.5",
                  "--fusion", fusion) == 0
    rep = json.loads((out / "metrics.json").read_text())
    assert rep["metrics"]["rspev"] < 3.0
    with open(out / "frames.csv") as f:
        rows = list(csv.DictReader(f))
    if fusion == "paper":
        assert all(float(r["acoustic_x"]) % 2 == 0 for r in rows[1:])  # half-size grid: 2 px steps
    else:  # sub-pixel peaks on the half-size grid, offset by the map's learnt bias: any position
        assert all(np.isfinite(float(r["acoustic_x"])) for r in rows)


def test_adaptive_rule_without_a_frame_rate_says_what_it_assumes(seq, tmp_path, capsys):
    out = tmp_path / "nofps"
    assert main(["track", "--visible", str(seq / "visible.npy"), "--init", "6,12,10,8", "--out", str(out)]) == 0
    assert "assumes 25 frames/s" in capsys.readouterr().err
