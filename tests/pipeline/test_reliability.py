"""Reliability: what a user can rely on when things go wrong, one test per case.

Cases (rows D1-D13 of the hostile-user campaign, then each promise built for them)
---------------------------------------------------------------------------------
* D1  a failed or killed rerun keeps the earlier complete result (and its summary) untouched;
      a bad parameter touches nothing, not even a fresh OUT.
* D2  a window (t0, dtf) longer than the clip is refused at once, with the numbers.
* D3  memory is bounded: chunks are sized to ``max_memory``, which leaves ``track.csv`` unchanged;
      ``locate`` under ``RLIMIT_AS`` on a large sparse MRAW completes or refuses cleanly.
* D4  a full disk leaves ``track.csv`` row-complete, and the message names the file (a real tmpfs
      where one can be mounted; a file object that refuses writes everywhere); so do the summaries.
* D5  every CIH / CIHX field the reader uses is checked (hypothesis over the CIHX fields; the CIH
      fields in tests/pipeline/io/test_mraw_bayer.py).
* D6  a second run on a held OUT is refused naming the holder's PID; a dead holder's lock is taken over.
* D7  files of an earlier run that a rerun does not write (figures, boxes_NAME.txt) are removed.
* D8  a NaN frame in a .npy keeps the frames before it and names the frame.
* D9  clear messages: npz ``fps`` as text or an array, ``--video-fps 0``, float32 beyond 1e30.
* D10 an unreachable scheduler fails within the connect timeout, leaving nothing on disk.
* D11 batch resume clears ``.partial`` debris; skipped rows have frames and seconds without an index.
* D12 the test command on a machine without the arch's driver: every test skipped with one reason;
      with ``VIBROTRACK_REQUIRE_ARCH=1`` (CI) the run fails instead.
* D13 float frames whose range is below ``theta1`` warn that nothing can be detected.
* acoustic: NaN samples and a channel count that disagrees with the geometry are refused naming the
  file; a failed rerun keeps the earlier maps.
* track --video: a failed rerun keeps the earlier boxes and overlay; no stale figures.
"""

import errno
import json
import os
import re
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import ARCH
from vibrotrack.pipeline.cli import main
from vibrotrack.pipeline.errors import InputError
from vibrotrack.pipeline.io.outputs import LOCK_NAME, STAGING_NAME, TRACK_HEADER

ROOT = Path(__file__).resolve().parents[2]
FPS, F0, HW = 1000.0, 100.0, 20.0
P = ["--fps", str(FPS), "--f0", str(F0), "--half-width", str(HW), "--theta1", "10", "--no-progress"]


def _flicker(T=200, H=24, W=32, seed=0):
    """Noise plus a patch flickering at F0 (a square wave at FPS), uint8."""
    rng = np.random.default_rng(seed)
    t = np.arange(T) / FPS
    fr = 100 + 10 * rng.standard_normal((T, H, W))
    fr[:, 5:12, 5:15] += 60 * np.sign(np.sin(2 * np.pi * F0 * t))[:, None, None]
    return fr.clip(0, 255).astype(np.uint8)


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    path = tmp_path_factory.mktemp("clip") / "clip.npy"
    np.save(path, _flicker())
    return path


def run_cli(argv, capsys):
    rc = main([str(a) for a in argv])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def _snapshot(folder):
    """The result in ``folder``: its files, without the lock and the staging folder."""
    return {p.name: p.read_bytes() for p in sorted(Path(folder).iterdir()) if p.is_file() and p.name != LOCK_NAME}


def _whole_rows(path):
    text = Path(path).read_text()
    lines = text.splitlines()
    assert text.endswith("\n") and lines[0] == TRACK_HEADER
    assert all(len(ln.split(",")) == 10 for ln in lines)
    return len(lines) - 1


# --------------------------------------------------------------------------- D1
def test_d1_failed_rerun_keeps_the_earlier_result(clip, tmp_path, capsys):
    keep = tmp_path / "keep"
    assert run_cli(["locate", clip, *P, "--figures", "--out", keep], capsys)[0] == 0
    before = _snapshot(keep)
    rc, _, err = run_cli(["locate", clip, *P, "--chunk", "0", "--out", keep], capsys)
    assert rc == 2 and "chunk must be > 0" in err and len(err.strip().splitlines()) == 1
    assert _snapshot(keep) == before and not (keep / STAGING_NAME).exists() and not (keep / LOCK_NAME).exists()
    fresh = tmp_path / "fresh"
    assert run_cli(["locate", clip, *P, "--video-fps", "0", "--out", fresh], capsys)[0] == 2
    assert not fresh.exists()


def test_d1_killed_rerun_keeps_the_earlier_result(clip, tmp_path, capsys):
    keep = tmp_path / "keep"
    assert run_cli(["locate", clip, *P, "--out", keep], capsys)[0] == 0
    before = _snapshot(keep)
    code = textwrap.dedent(f"""
        import os, signal
        from vibrotrack.pipeline.io import outputs
        write = outputs.TrackWriter.write
        def write_then_die(self, table):
            write(self, table)
            if self.rows >= 64:
                os.kill(os.getpid(), signal.SIGKILL)
        outputs.TrackWriter.write = write_then_die
        from vibrotrack.pipeline.cli import main
        main({[str(a) for a in ["locate", clip, *P, "--chunk", "32", "--out", keep]]!r})
    """)
    res = subprocess.run([sys.executable, "-c", code], env={**os.environ, "VIBROTRACK_ARCH": ARCH},
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == -signal.SIGKILL, res.stderr
    assert _snapshot(keep) == before  # the earlier track.csv and summary.json, whole
    assert _whole_rows(keep / STAGING_NAME / "track.csv") == 64  # what the killed run got to
    assert (keep / LOCK_NAME).exists()  # its holder is dead: the next run takes it over
    assert run_cli(["locate", clip, *P, "--out", keep], capsys)[0] == 0
    assert _snapshot(keep)["track.csv"] == before["track.csv"]
    assert sorted(os.listdir(keep)) == ["summary.json", "track.csv"]


# --------------------------------------------------------------------------- D2
@pytest.mark.arch_independent
@pytest.mark.parametrize("option", ["--t0", "--dtf"])
def test_d2_window_longer_than_the_clip_is_refused_at_once(clip, tmp_path, capsys, option):
    rc, _, err = run_cli(["locate", clip, *P, option, "5", "--out", tmp_path / "x"], capsys)
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert f"{option[2:]} = 5 s is 5000 frames" in err and "200 frames, 0.2 s" in err
    assert not (tmp_path / "x").exists()


# --------------------------------------------------------------------------- D3
def test_d3_chunks_sized_to_max_memory_give_the_same_track(clip, tmp_path, capsys):
    from vibrotrack.pipeline.vibration.folder import memory_plan
    from vibrotrack.pipeline.vibration.localizer import VibrationLocalizer

    loc = VibrationLocalizer(FPS, F0, HW)
    per_frame = 24 * 32 * (1 + 4 * 6)
    state = 2 * 4 * 24 * 32 * (loc.n0 + loc.nf)
    assert memory_plan(loc, (24, 32), 1, 256, state + 7 * per_frame) == 7
    assert memory_plan(loc, (24, 32), 1, 256, 1 << 30) == 256
    with pytest.raises(InputError, match="max_memory is 0 MiB"):
        memory_plan(loc, (24, 32), 1, 256, state)
    assert run_cli(["locate", clip, *P, "--out", tmp_path / "a"], capsys)[0] == 0
    assert run_cli(["locate", clip, *P, "--max-memory", str(state + 7 * per_frame), "--out", tmp_path / "b"],
                   capsys)[0] == 0
    assert json.loads((tmp_path / "b" / "summary.json").read_text())["parameters"]["chunk"] == 7
    assert (tmp_path / "a" / "track.csv").read_bytes() == (tmp_path / "b" / "track.csv").read_bytes()
    rc, _, err = run_cli(["locate", clip, *P, "--max-memory", "lots", "--out", tmp_path / "c"], capsys)
    assert rc == 2 and "--max-memory must be a size in bytes" in err


def test_d3_locate_under_an_address_space_limit_on_a_large_sparse_mraw(tmp_path):
    from vibrotrack.pipeline.io.mraw import write_mraw

    hdr = write_mraw(tmp_path / "big", np.zeros((1, 4, 4), np.uint8), 2000)
    lines = [ln for ln in open(hdr).read().splitlines() if not ln.startswith(("Image W", "Image H", "Total F"))]
    open(hdr, "w").write("\n".join(lines + ["Image Width : 8000", "Image Height : 8000", "Total Frame : 300"]) + "\n")
    os.truncate(tmp_path / "big.mraw", 8000 * 8000 * 300)  # 19.2 GB, sparse
    limit = (8000 * 8000 * 300) + (4 << 30)  # room to map the file, not to hold its windows
    out = tmp_path / "out"
    code = textwrap.dedent(f"""
        import resource, sys
        resource.setrlimit(resource.RLIMIT_AS, ({limit}, {limit}))
        from vibrotrack.pipeline.cli import main
        sys.exit(main(["locate", {hdr!r}, "--f0", "111", "--half-width", "20", "--out", {str(out)!r}]))
    """)
    res = subprocess.run([sys.executable, "-c", code], env={**os.environ, "VIBROTRACK_ARCH": ARCH},
                         capture_output=True, text=True, timeout=300)
    if res.returncode == 0:  # completed within the limit
        assert _whole_rows(out / "track.csv") == 300
    else:
        assert res.returncode == 2 and "Traceback" not in res.stderr
        assert len(res.stderr.strip().splitlines()) == 1 and "max_memory" in res.stderr, res.stderr
        assert not out.exists()


# --------------------------------------------------------------------------- D4
class _FullDisk:
    """A text file that takes ``room`` characters, half of a failing write, then refuses."""

    def __init__(self, fh, room):
        self.fh, self.room = fh, room

    def write(self, text):
        if len(text) > self.room:
            self.fh.write(text[: len(text) // 2])  # part of a row reaches the disk
            self.fh.flush()
            raise OSError(errno.ENOSPC, "No space left on device")
        self.room -= len(text)
        return self.fh.write(text)

    def __getattr__(self, name):
        return getattr(self.fh, name)


def test_d4_full_disk_leaves_whole_rows_and_names_the_file(clip, tmp_path, capsys, monkeypatch):
    from vibrotrack.pipeline.io import outputs

    init = outputs.TrackWriter.__init__

    def small_disk(self, path):
        init(self, path)
        self._fh = _FullDisk(self._fh, 3000)

    monkeypatch.setattr(outputs.TrackWriter, "__init__", small_disk)
    keep = tmp_path / "keep"
    keep.mkdir()
    (keep / "summary.json").write_text("{}")  # an earlier result stays as it was
    rc, _, err = run_cli(["locate", clip, *P, "--chunk", "16", "--out", keep], capsys)
    partial = keep / STAGING_NAME / "track.csv"
    assert rc == 2 and f"cannot write {partial}: the disk is full" in err and len(err.strip().splitlines()) == 1
    rows = _whole_rows(partial)
    assert 0 < rows < 200 and rows % 16 == 0 and f"holds {rows} complete rows" in err
    assert (keep / "summary.json").read_text() == "{}" and not (keep / LOCK_NAME).exists()


def test_d4_real_full_tmpfs(clip, tmp_path, capsys):
    mnt = tmp_path / "small"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mnt)], capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here (needs root); the file-object test covers the same path")
    try:
        free = os.statvfs(mnt).f_bavail * os.statvfs(mnt).f_frsize
        # two pages left: one for the lock file, one that track.csv (200 rows, ~6 kB) overflows
        (mnt / "filler").write_bytes(b"\0" * (free - 2 * 4096))
        rc, _, err = run_cli(["locate", clip, *P, "--chunk", "16", "--out", mnt / "o"], capsys)
        partial = mnt / "o" / STAGING_NAME / "track.csv"
        assert rc == 2 and f"cannot write {partial}" in err and len(err.strip().splitlines()) == 1
        assert 0 < _whole_rows(partial) < 200
        from vibrotrack.pipeline.io.outputs import write_summary

        (mnt / "more").write_bytes(b"\0" * (os.statvfs(mnt).f_bavail * os.statvfs(mnt).f_frsize))
        with pytest.raises(OSError, match=f"cannot write {mnt / 'summary.json'}: the disk is full"):
            write_summary(mnt / "summary.json", {"text": "x" * 10000})
    finally:
        subprocess.run(["umount", str(mnt)], check=False)


# --------------------------------------------------------------------------- D5
CIHX_TAGS = ["recordRate", "totalFrame", "width", "height", "type", "bit", "depth", "side"]


@pytest.mark.arch_independent
@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(tag=st.sampled_from(CIHX_TAGS),
       value=st.one_of(st.integers(-10 ** 12, 10 ** 12).map(str), st.text(alphabet="abc019.-eE ", max_size=8),
                       st.sampled_from(["0", "1", "8", "12", "16", "Higher", "Lower", "Raw", "Mono", "1e308", "inf",
                                        "nan", ""])))
def test_d5_fuzzed_cihx_reads_or_refuses_in_one_line(tmp_path, tag, value):
    from vibrotrack.pipeline.io.mraw import write_mraw
    from vibrotrack.pipeline.io.sources import open_source

    hdr = write_mraw(tmp_path / "z", np.arange(2 * 4 * 4, dtype=np.uint16).reshape(2, 4, 4), 1000, bits=16,
                     header="cihx")
    text = open(hdr, encoding="utf-8").read()
    text, n = re.subn(f"<{tag}>[^<]*</{tag}>", f"<{tag}>{value}</{tag}>", text, count=1)
    assert n == 1
    open(hdr, "w", encoding="utf-8").write(text)
    try:
        with open_source(hdr) as src:
            frames = src.read()
        assert frames.ndim == 3 and frames.shape[0] >= 1  # another size or count that the file holds
    except InputError as exc:  # naming the header or the .mraw beside it
        assert "\n" not in str(exc) and str(tmp_path / "z") in str(exc)


# --------------------------------------------------------------------------- D6
def test_d6_second_run_is_refused_naming_the_holder_and_a_dead_lock_taken_over(clip, tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (out / LOCK_NAME).write_text(f"{holder.pid}\n")
        rc, _, err = run_cli(["locate", clip, *P, "--out", out], capsys)
        assert rc == 2 and f"in use by another run (PID {holder.pid}" in err
        assert sorted(os.listdir(out)) == [LOCK_NAME]
    finally:
        holder.kill()
        holder.wait()
    rc, _, err = run_cli(["locate", clip, *P, "--out", out], capsys)  # the holder is dead now
    assert rc == 0, err
    assert sorted(os.listdir(out)) == ["summary.json", "track.csv"]


# --------------------------------------------------------------------------- D7
def test_d7_stale_figures_of_an_earlier_run_are_removed(clip, tmp_path, capsys):
    out = tmp_path / "o"
    assert run_cli(["locate", clip, *P, "--figures", "--out", out], capsys)[0] == 0
    assert {"maps.png", "timeseries.png", "trajectory.png"} <= set(os.listdir(out))
    (out / "notes.txt").write_text("mine")  # not an output of locate: kept
    assert run_cli(["locate", clip, *P, "--out", out], capsys)[0] == 0
    assert sorted(os.listdir(out)) == ["notes.txt", "summary.json", "track.csv"]


# --------------------------------------------------------------------------- D8
def test_d8_nan_frame_keeps_the_frames_before_it(tmp_path, capsys):
    a = _flicker().astype(np.float32)
    a[150, 3, 4] = np.nan
    np.save(tmp_path / "nan.npy", a)
    out = tmp_path / "o"
    rc, _, err = run_cli(["locate", tmp_path / "nan.npy", *P, "--out", out], capsys)  # one chunk of 256
    assert rc == 2 and "frame 150 holds NaN" in err and "nan.npy" in err
    assert _whole_rows(out / "track.csv") == 150
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and summary["stopped_at_frame"] == 150


# --------------------------------------------------------------------------- D9
@pytest.mark.arch_independent
@pytest.mark.parametrize("fps, words", [(np.array("2000"), "member 'fps' must be one number"),
                                        (np.array([1000.0, 2000.0]), "must be one number (frames per second); "
                                                                     "got float64 of shape (2,)")])
def test_d9_npz_fps_must_be_one_number(tmp_path, capsys, fps, words):
    np.savez(tmp_path / "c.npz", frames=_flicker(), fps=fps)
    rc, _, err = run_cli(["locate", tmp_path / "c.npz", "--f0", F0, "--half-width", HW, "--out", tmp_path / "o"],
                         capsys)
    assert rc == 2 and words in err and "c.npz" in err


def test_d9_video_fps_zero_and_huge_float_frames(clip, tmp_path, capsys):
    rc, _, err = run_cli(["locate", clip, *P, "--video", "--video-fps", "0", "--out", tmp_path / "o"], capsys)
    assert rc == 2 and "video_fps must be > 0; got 0.0" in err
    a = _flicker().astype(np.float32)
    a[120:] *= np.float32(1e32)
    np.save(tmp_path / "huge.npy", a)
    rc, _, err = run_cli(["locate", tmp_path / "huge.npy", *P, "--out", tmp_path / "h"], capsys)
    assert rc == 2 and "huge.npy: frame 120 holds NaN, inf or a value beyond +-1e30" in err
    assert _whole_rows(tmp_path / "h" / "track.csv") == 120


# --------------------------------------------------------------------------- D10
@pytest.mark.arch_independent
def test_d10_unreachable_scheduler_fails_fast_and_writes_nothing(clip, tmp_path):
    pytest.importorskip("distributed")
    from vibrotrack.pipeline.scaleout.batch import run_batch

    out = tmp_path / "out"
    with pytest.raises(InputError, match=r"cannot reach the Dask scheduler at 'tcp://127.0.0.1:1' within 1 s"):
        run_batch([clip], out, "locate", options={"f0": F0, "half_width": HW}, scheduler="tcp://127.0.0.1:1",
                  connect_s=1.0)
    assert not out.exists()


# --------------------------------------------------------------------------- D11
@pytest.mark.arch_independent
def test_d11_resume_clears_partial_debris_and_fills_skipped_rows(tmp_path):
    from vibrotrack.pipeline.scaleout.batch import PARTIAL_DIR, run_batch

    out = tmp_path / "out"
    (out / "r1").mkdir(parents=True)
    (out / "r1" / "summary.json").write_text(json.dumps({"frames": 140, "wall_s": 1.23456}))
    (out / "r2").mkdir()
    (out / "r2" / "frames.csv").write_text("frame,time\n0,0\n1,0.1\n2,0.2\n")
    (out / "r2" / "metrics.json").write_text(json.dumps({"seconds": 0.5}))
    debris = out / PARTIAL_DIR / "killedrun" / "r3.0123456789ab"
    debris.mkdir(parents=True)
    (debris / "track.csv").write_text(TRACK_HEADER + "\n0,0.0")
    rows = run_batch([tmp_path / "r1.npy", tmp_path / "r2"], out, "locate", options={"f0": F0, "half_width": HW})
    assert [(r["status"], r["frames"], r["seconds"]) for r in rows] == [("skipped", 140, 1.235), ("skipped", 3, 0.5)]
    assert sorted(os.listdir(out)) == ["index.csv", "r1", "r2"]  # no .partial, no lock
    assert "r1,skipped,140,1.235," in (out / "index.csv").read_text()


# --------------------------------------------------------------------------- D12
def _pytest_on(arch, require):
    env = {**os.environ, "VIBROTRACK_ARCH": arch}
    env.pop("VIBROTRACK_REQUIRE_ARCH", None)
    if require:
        env["VIBROTRACK_REQUIRE_ARCH"] = "1"
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rs",
                           "tests/pipeline/fusion/test_metrics.py"], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=300)


@pytest.mark.skipif(ARCH != "cpu", reason="runs pytest in subprocesses: once, in the cpu half")
def test_d12_missing_arch_skips_every_test_with_one_reason_or_fails_when_required():
    # metal never starts on Linux: it stands in for a machine without a Vulkan driver
    if sys.platform == "darwin":
        pytest.skip("metal may start on macOS")
    res = _pytest_on("metal", require=False)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "metal is not available here" in res.stdout
    assert " passed" not in res.stdout and "skipped" in res.stdout
    res = _pytest_on("metal", require=True)
    assert res.returncode != 0
    assert "metal is not available here" in res.stdout + res.stderr


# --------------------------------------------------------------------------- D13
def test_d13_float_frames_below_theta1_warn(tmp_path, capsys):
    np.save(tmp_path / "unit.npy", (_flicker() / 255.0).astype(np.float32))
    rc, _, err = run_cli(["locate", tmp_path / "unit.npy", *P, "--out", tmp_path / "o"], capsys)
    assert rc == 0
    assert "warning: the frames are float32 from" in err and "smaller than theta1 = 10" in err
    assert "theta1" in json.loads((tmp_path / "o" / "summary.json").read_text())["dtype_hint"]


# --------------------------------------------------------------------------- acoustic
@pytest.fixture
def array_recording(tmp_path):
    from vibrotrack.pipeline.acoustic import imaging as A

    mics = A.iit_like_geometry()[::8]  # 16 microphones
    A.write_geometry(tmp_path / "g.xml", mics)
    sig = np.random.default_rng(0).standard_normal((2048, len(mics))).astype(np.float32)
    np.save(tmp_path / "s.npy", sig)
    return tmp_path, sig


def _acoustic(d, signals, out, capsys):
    return run_cli(["acoustic", "--signals", d / signals, "--geometry", d / "g.xml", "--fps", "8", "--sample-rate",
                    "8192", "--image-size", "160x120", "--grid", "6x8", "--reference", "--out", out], capsys)


@pytest.mark.arch_independent
def test_acoustic_nan_samples_and_channel_mismatch_keep_earlier_maps(array_recording, capsys):
    d, sig = array_recording
    assert _acoustic(d, "s.npy", d / "maps.npy", capsys)[0] == 0
    before = (d / "maps.npy").read_bytes()
    bad = sig.copy()
    bad[1000, 3] = np.nan
    np.save(d / "nan.npy", bad)
    np.save(d / "fewer.npy", sig[:, :15])
    rc, _, err = _acoustic(d, "nan.npy", d / "maps.npy", capsys)
    assert rc == 2 and "nan.npy: sample 1000 of channel 3 is nan" in err
    rc, _, err = _acoustic(d, "fewer.npy", d / "maps.npy", capsys)
    assert rc == 2 and "fewer.npy: the signals have 15 channels but the geometry has 16 microphones" in err
    assert (d / "maps.npy").read_bytes() == before
    assert sorted(p.name for p in d.iterdir()) == ["fewer.npy", "g.xml", "maps.npy", "nan.npy", "s.npy"]


# --------------------------------------------------------------------------- track --video
def test_track_video_failed_rerun_keeps_result_and_no_stale_figures(tmp_path, capsys):
    rng = np.random.default_rng(1)
    vis = rng.integers(0, 255, (10, 40, 48, 3), dtype=np.uint8)
    vis[:, 10:20, 12:24] = 250
    np.save(tmp_path / "v.npy", vis)
    gt = tmp_path / "gt.txt"
    gt.write_text("12,10,12,10\n" * 10)
    out = tmp_path / "o"
    base = ["track", "--visible", tmp_path / "v.npy", "--fps", "24", "--init", "12,10,12,10", "--tracker", "vtm",
            "--arch", ARCH, "--out", out]
    rc, _, err = run_cli([*base, "--video", "--figures", "--groundtruth", gt, "--compare", "vpf"], capsys)
    assert rc == 0, err
    before = _snapshot(out)
    assert {"overlay.mp4", "boxes_vpf.txt", "success.png"} <= set(before)
    rc, _, err = run_cli([*base, "--video", "--groundtruth", tmp_path / "missing.txt"], capsys)
    assert rc == 2 and "missing.txt" in err
    assert _snapshot(out) == before
    assert run_cli([*base, "--video"], capsys)[0] == 0
    assert sorted(os.listdir(out)) == ["boxes.txt", "frames.csv", "overlay.mp4"]
