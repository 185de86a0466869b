"""`vibrotrack synth`, `vibrotrack locate` and `vibrotrack demo`, in-process through main(argv)."""

import json

import cv2
import numpy as np
import pytest

from vibrotrack.pipeline.cli import main
from vibrotrack.pipeline.io.outputs import TRACK_HEADER, read_track

LOCATE = ["--f0", "110", "--half-width", "10", "--t0", "0.009", "--dtf", "0.036", "--theta1", "30"]


@pytest.fixture(scope="module")
def fan_npy(tmp_path_factory):
    d = tmp_path_factory.mktemp("fan")
    out = d / "fan.npy"
    assert main(["synth", "fan", "--out", str(out), "--size", "48x64", "--frames", "260", "--seed", "4"]) == 0
    return out


def run_cli(argv, capsys):
    rc = main([str(a) for a in argv])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


@pytest.mark.arch_independent
def test_synth_fan_writes_frames_truth_params_deterministically(fan_npy, tmp_path, capsys):
    a = np.load(fan_npy)
    assert a.shape == (260, 48, 64) and a.dtype == np.uint8
    truth = np.genfromtxt(fan_npy.with_suffix(".csv"), delimiter=",", names=True)
    assert truth.dtype.names == ("frame", "cx", "cy") and len(truth) == 260
    params = json.loads(fan_npy.with_suffix(".json").read_text())
    assert params["fps"] == 2000.0 and params["seed"] == 4 and len(params["fans"]) == 3
    rc, _, _ = run_cli(["synth", "fan", "--out", tmp_path / "again.npy", "--size", "48x64", "--frames", "260",
                        "--seed", "4"], capsys)
    assert rc == 0
    np.testing.assert_array_equal(np.load(tmp_path / "again.npy"), a)


@pytest.mark.arch_independent
def test_synth_multicopter(tmp_path, capsys):
    rc, out, _ = run_cli(["synth", "multicopter", "--out", tmp_path / "mc.npy", "--size", "64x96", "--frames", "30",
                          "--people", "2"], capsys)
    assert rc == 0 and "mc.npy" in out
    assert np.load(tmp_path / "mc.npy").shape == (30, 64, 96)
    assert (tmp_path / "mc.csv").read_text().splitlines()[0] == "frame,cx,cy"


def test_locate_writes_track_summary_figures_video(fan_npy, tmp_path, capsys):
    out = tmp_path / "run"
    rc, stdout, err = run_cli(["locate", fan_npy, *LOCATE, "--out", out, "--figures", "--video", "--chunk", "64",
                               "--maps", "210,259", "--progress"], capsys)
    assert rc == 0, err
    lines = (out / "track.csv").read_text().splitlines()
    assert lines[0] == TRACK_HEADER == "frame,time_s,valid,count,cx,cy,x0,y0,x1,y1"
    assert len(lines) == 261
    tab = read_track(out / "track.csv")
    np.testing.assert_array_equal(tab["frame"], np.arange(260))
    np.testing.assert_allclose(tab["time_s"], np.arange(260) / 2000.0, atol=1e-6)
    summary = json.loads((out / "summary.json").read_text())
    warm = summary["parameters"]["warmup_frames"]
    for i, line in enumerate(lines[1:]):
        cells = line.split(",")
        assert len(cells) == 10
        if i < warm:
            assert cells[2:] == ["0", "0", "", "", "", "", "", ""]
        else:
            assert cells[2] == "1" and int(cells[3]) > 0 and all(cells[4:])
    truth = np.genfromtxt(fan_npy.with_suffix(".csv"), delimiter=",", names=True)
    v = tab["valid"]
    assert np.abs(tab["cx"][v] - truth["cx"][v]).max() < 1.0 and np.abs(tab["cy"][v] - truth["cy"][v]).max() < 1.0
    for key in ("parameters", "frames", "processing_fps", "arch", "versions", "input"):
        assert key in summary
    assert summary["frames"] == 260 and summary["complete"] is True and summary["parameters"]["fps"] == 2000.0
    assert summary["versions"]["taichi"] == "1.7.4"
    first = summary["first_result"]
    assert first["frames"] == 64 and first["seconds"] > 0 and summary["frames_per_second"] > 0
    assert (260 - 64) / summary["frames_per_second"] < summary["wall_s"]  # the frames after the first chunk
    assert "first result (64 frames) after" in stdout and "frames/s" in stdout
    for name in ("maps.png", "timeseries.png", "trajectory.png"):
        assert (out / name).stat().st_size > 5000
    cap = cv2.VideoCapture(str(out / "overlay.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 260
    cap.release()
    assert "locate" in err  # tqdm bar on stderr
    assert "260 frames" in stdout


def test_locate_multicopter_centroid_near_truth(tmp_path, capsys):
    # the vibration paper §4 parameters: 1000 fps, f0 = 80 +- 20 Hz, T0 = 1/f0, dTf = 44 ms, theta1 = 20, theta2 = 0.5
    rc, _, _ = run_cli(["synth", "multicopter", "--out", tmp_path / "mc.npy", "--size", "96x128", "--frames", "260",
                        "--seed", "1"], capsys)
    assert rc == 0
    rc, _, err = run_cli(["locate", tmp_path / "mc.npy", "--f0", "80", "--half-width", "20", "--dtf", "0.044",
                          "--theta1", "20", "--theta2", "0.5", "--out", tmp_path / "o"], capsys)
    assert rc == 0, err
    tab = read_track(tmp_path / "o" / "track.csv")
    truth = np.genfromtxt(tmp_path / "mc.csv", delimiter=",", names=True)
    det = tab["valid"] & (tab["count"] > 0)
    assert det.sum() > 100
    err_px = np.hypot(tab["cx"][det] - truth["cx"][det], tab["cy"][det] - truth["cy"][det])
    assert np.median(err_px) < 3.0 and err_px.max() < 7.0  # the vibration paper §4: within ~7 px


def _fan_folder(d, n=40, odd=None, corrupt=None):
    from vibrotrack.pipeline.synth.hfr import Fan, render_fan_scene

    frames, _, _ = render_fan_scene((24, 24), n_frames=n, fans=[Fan(center=(12, 12), radius=6)])
    d.mkdir()
    for i, f in enumerate(frames):
        if i == odd:
            f = np.zeros((20, 24), np.uint8)
        cv2.imwrite(str(d / f"frame{i}.png"), f)
    if corrupt is not None:
        (d / f"frame{corrupt}.png").write_bytes(b"broken")
    return d


def _bad_cases(tmp):
    np.save(tmp / "bare.npy", np.zeros((10, 8, 8), np.uint8))
    (tmp / "corrupt.npy").write_bytes(b"\x93NUMPY\x01\x00garbage")
    (tmp / "junk.mp4").write_bytes(b"\x00\x01" * 64)
    (tmp / "empty").mkdir()
    _fan_folder(tmp / "sizes", n=80, odd=7)  # both windows (18, 72 frames) fit in the clip
    np.save(tmp / "ok.npy", np.zeros((10, 8, 8), np.uint8))
    return {
        "missing": ([tmp / "missing.npy", "--fps", "2000"], "no such file"),
        "unreadable": ([tmp / "junk.mp4"], "cannot open as a video"),
        "no images": ([tmp / "empty", "--fps", "2000"], "holds no images"),
        "sizes": ([tmp / "sizes", "--fps", "2000"], "frame 7 is 24x20 pixels"),
        "no fps": ([tmp / "bare.npy"], "give it with fps"),
        "nyquist": ([tmp / "ok.npy", "--fps", "200"], "Nyquist"),
        "corrupt npy": ([tmp / "corrupt.npy", "--fps", "2000"], "not a readable .npy"),
        "bad maps": ([tmp / "ok.npy", "--fps", "2000", "--maps", "a,b"], "--maps must be integers"),
    }


def test_bad_inputs_one_line_and_status(tmp_path, capsys):
    for name, (argv, words) in _bad_cases(tmp_path).items():
        rc, _, err = run_cli(["locate", *argv, *LOCATE, "--out", tmp_path / "o"], capsys)
        assert rc == 2, name
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("vibrotrack locate: error:"), (name, err)
        assert words in lines[0], (name, lines[0])
        assert "Traceback" not in err


def test_source_breaking_midway_leaves_complete_outputs(tmp_path, capsys):
    d = _fan_folder(tmp_path / "frames", n=80, corrupt=29)
    out = tmp_path / "o"
    rc, _, err = run_cli(["locate", d, "--fps", "2000", *LOCATE, "--out", out, "--chunk", "8"], capsys)
    assert rc == 2
    assert "frame 29" in err and "frame29.png" in err and len(err.strip().splitlines()) == 1
    lines = (out / "track.csv").read_text().splitlines()
    assert lines[0] == TRACK_HEADER and len(lines) == 1 + 29
    assert [int(line.split(",")[0]) for line in lines[1:]] == list(range(29))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and summary["stopped_at_frame"] == 29 and summary["frames"] == 29
    assert "frame29.png" in summary["error"]


def test_demo(tmp_path, capsys):
    rc, out, err = run_cli(["demo", "--out", tmp_path / "demo", "--size", "64", "--duration", "0.15"], capsys)
    assert rc == 0, err
    for name in ("scene.npy", "scene.csv", "scene.json", "track.csv", "summary.json", "maps.png",
                 "timeseries.png", "trajectory.png", "overlay.mp4"):
        assert (tmp_path / "demo" / name).exists(), name
    summary = json.loads((tmp_path / "demo" / "summary.json").read_text())
    assert summary["frames_detected"] > 50 and summary["demo"]["frames_with_box_over_a_distractor"] == 0
    assert summary["first_result"]["frames"] == 256 and summary["frames_per_second"] > 0
    assert "wrote" in out and "first result (256 frames) after" in out


@pytest.mark.arch_independent
@pytest.mark.parametrize("argv, words", [
    (["fan", "--out", "x.avi", "--frames", "4"], "out_npy must end in .npy"),
    (["fan", "--out", "x.npy", "--frames", "4", "--tilt", "100"], "tilt must be within 0..90"),
    (["multicopter", "--out", "x.npy", "--frames", "4", "--flap-hz", "80,90"], "flap_hz needs 4 frequencies"),
])
def test_synth_bad_arguments(tmp_path, capsys, argv, words):
    argv = [str(tmp_path / a) if a.startswith("x.") else a for a in argv]
    rc, _, err = run_cli(["synth", *argv], capsys)
    assert rc == 2 and words in err and len(err.strip().splitlines()) == 1


def test_locate_clip_shorter_than_warm_up_says_so(fan_npy, tmp_path, capsys):
    short = tmp_path / "short.npy"
    np.save(short, np.load(fan_npy)[:80])  # each window fits (18, 72 frames), the warm-up does not
    out = tmp_path / "run"
    rc, stdout, err = run_cli(["locate", short, *LOCATE, "--fps", 2000, "--out", out], capsys)
    assert rc == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == 80 and summary["frames_valid"] == 0
    assert "fewer than the" in summary["warning"] and "warning: the clip has 80 frames" in err
