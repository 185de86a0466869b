"""Scale-out on Dask: batches of recordings, tiles of one recording, worker set-up.

One module-scoped LocalCluster of 2 worker processes on loopback (no dashboard) serves every test
that needs workers; the workers initialise the arch under test (VIBROTRACK_ARCH) lazily in their
task thread.
"""

import csv
import json
import os
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

from vibrotrack import kernels  # noqa: E402
from vibrotrack.pipeline.scaleout import batch, tiling, workers  # noqa: E402
from vibrotrack.pipeline.cli import main as cli_main  # noqa: E402

ARCH = os.environ.get("VIBROTRACK_ARCH", "cpu").strip().lower() or "cpu"
FPS, F0, HW = 1000.0, 100.0, 20.0
LOCATE_OPTS = {"fps": FPS, "f0": F0, "half_width": HW, "theta1": 10.0}
# summary.json / metrics.json fields that are wall times (differ between any two runs)
TIMING_KEYS = {"wall_s", "feature_s", "processing_fps", "seconds", "frames_per_second"}


def _recording(seed, T=150, H=24, W=32, dtype=np.uint8, box=(5, 12, 5, 15), f=F0):
    """Noise plus a patch flickering at ``f`` Hz (a square wave at FPS)."""
    rng = np.random.default_rng(seed)
    t = np.arange(T) / FPS
    fr = 100 + 10 * rng.standard_normal((T, H, W))
    y0, y1, x0, x1 = box
    fr[:, y0:y1, x0:x1] += 60 * np.sign(np.sin(2 * np.pi * f * t + seed))[:, None, None]
    fr = fr.clip(0, 255)
    return fr.astype(dtype) if dtype != np.float32 else fr.astype(np.float32)


@pytest.fixture(scope="module")
def client():
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # runners defined here run on the workers
    with workers.dask_client(workers=2, arch=ARCH) as c:
        yield c


# --------------------------------------------------------------------------- Taichi's thread
def test_kernel_from_another_thread_is_a_clear_error(arch):
    kernels.ensure_init()  # the main thread initialised Taichi (conftest)
    caught = []

    def other():
        try:
            kernels.ensure_init()
        except Exception as exc:  # noqa: BLE001
            caught.append(exc)

    th = threading.Thread(target=other)
    th.start()
    th.join()
    assert len(caught) == 1 and isinstance(caught[0], kernels.BackendError)
    assert "threads_per_worker=1" in str(caught[0])


def _thread_check_on_worker():
    """On a worker: init in the task thread, then try a kernel call from a fresh thread."""
    arch = workers.worker_init()
    out = {}

    def other():
        try:
            kernels.ensure_init()
            out["error"] = None
        except kernels.BackendError as exc:
            out["error"] = str(exc)

    th = threading.Thread(target=other)
    th.start()
    th.join()
    return arch, threading.get_ident() == batch_thread_ident(), out["error"]


def batch_thread_ident():
    from vibrotrack.kernels import _backend

    return _backend._state["thread"]


def test_workers_init_in_their_task_thread(client):
    res = client.run(lambda: os.environ.get("VIBROTRACK_ARCH"))
    assert set(res.values()) == {ARCH}
    futs = [client.submit(_thread_check_on_worker, pure=False, workers=[w]) for w in res]
    for arch, same_thread, err in client.gather(futs):
        assert arch == ARCH
        assert same_thread  # Taichi was initialised in the task thread
        assert err is not None and "must run in the thread that initialised Taichi" in err


def test_multithreaded_workers_are_refused():
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                      dashboard_address="127.0.0.1:0") as cl, \
            Client(cl) as c:
        with pytest.raises(kernels.BackendError, match="--nthreads 1"):
            workers.check_client(c)


# --------------------------------------------------------------------------- tiles
def _feature_args():
    from vibrotrack.pipeline.vibration.localizer import VibrationLocalizer

    loc = VibrationLocalizer(FPS, F0, HW, theta1=10.0)
    return loc, (loc.sos, loc.n0, loc.nf, loc.theta1, loc.theta2)


def _untiled(frames, args, chunk, maps=None):
    feat = kernels.VibrationFeature(args[0], frames.shape[1:3], *args[1:])
    return [feat.process(frames[s:s + chunk], maps=maps) for s in range(0, len(frames), chunk)]


FIELDS = ("frame", "count", "cx", "cy", "x0", "y0", "x1", "y1", "valid")


def _assert_same_feature(got, parts):
    for k in FIELDS:
        want = np.concatenate([getattr(p, k) for p in parts])
        g = getattr(got, k)
        assert g.dtype == want.dtype, k
        np.testing.assert_array_equal(g, want, err_msg=k)  # bit for bit
    maps = {m: v for p in parts for m, v in p.maps.items()}
    assert sorted(got.maps) == sorted(maps)
    for m, v in maps.items():
        for key in v:
            assert got.maps[m][key].dtype == v[key].dtype
            np.testing.assert_array_equal(got.maps[m][key], v[key], err_msg=f"map {key} of frame {m}")


# one dtype besides uint8 (each dtype compiles the feature kernel once per process)
@pytest.mark.parametrize("dtype,shape,tiles,chunk", [
    (np.uint8, (37, 45), 3, 50),
    (np.uint8, (20, 33), (4, 5), 40),
    (np.uint8, (16, 16), (16, 1), 150),
    (np.float32, (37, 45), (2, 3), 64),
])
def test_tiled_feature_equals_untiled(arch, dtype, shape, tiles, chunk):
    H, W = shape
    frames = _recording(1, T=150, H=H, W=W, dtype=dtype, box=(3, min(H, 14), 4, min(W, 20)))
    _, args = _feature_args()
    maps = [60, 149]
    parts = _untiled(frames, args, chunk, maps)
    assert np.concatenate([p.count for p in parts]).max() > 0  # something vibrates
    got = tiling.tiled_feature(frames, *args, tiles=tiles, chunk=chunk, maps=maps)
    _assert_same_feature(got, parts)


def test_tile_grid_covers_once_and_rejects_bad_grids():
    grid = tiling.tile_grid((7, 10), (3, 4))
    cover = np.zeros((7, 10), int)
    for y0, y1, x0, x1 in grid:
        cover[y0:y1, x0:x1] += 1
    assert (cover == 1).all() and len(grid) == 12
    for bad in [(8, 1), 0, (1, 11), "2", (2, 2, 2)]:
        with pytest.raises(ValueError):
            tiling.tile_grid((7, 10), bad)


def test_integer_sums_from_centroids_exact_or_refused():
    from types import SimpleNamespace

    count = np.array([0, 3, 7, 1_000_003])
    sums = np.array([0, 1, 40, 123_456_789_012])
    res = SimpleNamespace(cx=np.where(count > 0, sums / np.maximum(count, 1), -1.0))
    np.testing.assert_array_equal(tiling._exact_sum(res, "sx", res.cx, count, 2 ** 20), sums)
    res.sx = sums + 1  # a kernel reporting the sums itself is believed
    np.testing.assert_array_equal(tiling._exact_sum(res, "sx", res.cx, count, 2 ** 20), sums + 1)
    f32 = SimpleNamespace(cx=np.array([np.float32(1 / 3)], np.float64))  # a float32 centroid is not exact
    with pytest.raises(RuntimeError, match="integer sum"):
        tiling._exact_sum(f32, "sx", f32.cx, np.array([3]), 10)
    with pytest.raises(ValueError, match="too large"):
        tiling._exact_sum(SimpleNamespace(cx=np.array([1.0])), "sx", np.array([1.0]), np.array([2 ** 30]), 2 ** 21)


def test_tiles_on_the_cluster_equal_one_process(client, tmp_path):
    loc, args = _feature_args()
    frames = _recording(2, T=160, H=30, W=40)
    path = tmp_path / "rec.npy"
    np.save(path, frames)
    parts = _untiled(frames, args, 64, [100])
    got = tiling.tiled_feature(frames, *args, tiles=(2, 2), chunk=64, maps=[100], client=client)
    _assert_same_feature(got, parts)
    # a path: every worker reads its own tile from the memory-mapped file
    ref = loc.run(os.fspath(path), chunk=64, maps=[100])
    got = tiling.locate_tiled(path, loc, tiles=3, chunk=64, maps=[100], client=client)
    np.testing.assert_array_equal(got.first_frame, ref.first_frame)
    for k in ref.table:
        assert got.table[k].dtype == ref.table[k].dtype
        np.testing.assert_array_equal(got.table[k], ref.table[k], err_msg=k)
    for k in ref.maps[100]:
        np.testing.assert_array_equal(got.maps[100][k], ref.maps[100][k])


# --------------------------------------------------------------------------- surfaces
def _av_streams(T=40, H=36, W=44, seed=3):
    rng = np.random.default_rng(seed)
    vis = rng.integers(0, 120, (T, H, W, 3), dtype=np.uint8)
    ac = rng.random((T, H, W)).astype(np.float32)
    for t in range(T):
        x = 6 + (t * 7) % 22  # jumps now and then: the gate fires
        vis[t, 10:22, x:x + 12] = 220
        ac[t, 8:24, x:x + 12] += 3
    return {"visible": vis, "acoustic": ac}, (6, 10, 12, 12)


def test_surfaces_parallel_equal_one_batch(client):
    streams, (x, y, w, h) = _av_streams()
    vis = streams["visible"]
    tpl = vis[0, y:y + h, x:x + w]
    s_ref, st_ref = kernels.TemplateMatcher(tpl, vis.shape[1:]).stats(vis)
    s, st = tiling.surfaces_parallel(vis, tpl, block=9, client=client)
    np.testing.assert_array_equal(s, s_ref)
    for f in ("max", "x", "y", "mean", "std"):
        np.testing.assert_array_equal(getattr(st, f), getattr(st_ref, f), err_msg=f)
    _, st2 = tiling.surfaces_parallel(vis, tpl, block=16, keep_surfaces=False, client=client)
    np.testing.assert_array_equal(st2.x, st_ref.x)


def test_track_parallel_equals_sequential_fusion(client):
    import inspect

    from vibrotrack.pipeline.fusion.trackers import FusionTracker, TemplateTracker

    streams, box = _av_streams()
    T, block = len(streams["visible"]), 8
    tr = FusionTracker({k: v[0] for k, v in streams.items()}, box, fusion="paper")
    ref = [tr.start({k: v[0] for k, v in streams.items()})]
    for s in range(1, T, block):
        ref += tr.step_batch({k: v[s:s + block] for k, v in streams.items()})
    assert any(m.gated for st in ref for m in st.modalities)  # the sequential gate matters here
    got = tiling.track_parallel(streams, box, block=block, client=client)
    assert len(got) == len(ref)
    for a, b in zip(got, ref):
        np.testing.assert_array_equal(a.box, b.box)
        np.testing.assert_array_equal(a.weights, b.weights)
        assert a.modalities == b.modalities
    with pytest.raises(ValueError, match="fixed template"):
        tiling.track_parallel(streams, box, client=client, update="always")
    if "scale" in inspect.signature(TemplateTracker.__init__).parameters:
        with pytest.raises(ValueError, match="scale=1"):
            tiling.track_parallel(streams, box, client=client, scale=0.5)


# --------------------------------------------------------------------------- batches
def _strip(obj, out_dir):
    """A JSON document without wall times, with its output folder's path made neutral."""
    text = json.dumps(obj)
    text = text.replace(os.fspath(out_dir), "OUT")
    obj = json.loads(text)

    def walk(o):
        if isinstance(o, dict):
            return {k: walk(v) for k, v in o.items() if k not in TIMING_KEYS}
        if isinstance(o, list):
            return [walk(v) for v in o]
        return o

    return walk(obj)


def _index(out):
    with open(Path(out) / "index.csv", newline="") as f:
        return {r["recording"]: r for r in csv.DictReader(f)}


def test_batch_locate_equals_single_command(client, tmp_path):
    recs = tmp_path / "recs"
    recs.mkdir()
    for i in range(3):
        np.save(recs / f"r{i}.npy", _recording(10 + i, T=140))
    (recs / "broken.npy").write_bytes(b"not an array")
    manifest = tmp_path / "manifest.csv"
    manifest.write_text("recording,name,theta1\nrecs/r0.npy,,12\nrecs/r1.npy,one,\nrecs/broken.npy,,\n"
                        "recs/r2.npy,,8.5\n")
    out = tmp_path / "out"
    rows = batch.run_batch(manifest, out, "locate", options=LOCATE_OPTS, client=client)
    assert [r["recording"] for r in rows] == ["r0", "one", "broken", "r2"]
    idx = _index(out)
    assert {k: v["status"] for k, v in idx.items()} == {"r0": "done", "one": "done", "broken": "failed", "r2": "done"}
    assert "broken.npy" in idx["broken"]["error"] and idx["r0"]["frames"] == "140"
    assert not (out / "broken").exists() and not (out / batch.PARTIAL_DIR).exists()
    # each recording alone through the single command gives the same files
    for name, rec, theta1 in [("r0", "r0", "12"), ("one", "r1", "10.0"), ("r2", "r2", "8.5")]:
        alone = tmp_path / f"alone_{name}"
        argv = ["locate", os.fspath(recs / f"{rec}.npy"), "--out", os.fspath(alone), "--fps", str(FPS),
                "--f0", str(F0), "--half-width", str(HW), "--theta1", theta1, "--no-progress"]
        assert cli_main(argv) == 0
        assert sorted(os.listdir(out / name)) == sorted(os.listdir(alone))
        assert (out / name / "track.csv").read_bytes() == (alone / "track.csv").read_bytes()
        got = _strip(json.loads((out / name / "summary.json").read_text()), out / name)
        want = _strip(json.loads((alone / "summary.json").read_text()), alone)
        assert got == want
    # a re-run skips the complete ones (nothing rewritten) and retries the failed one
    stamp = {n: (out / n / "track.csv").stat().st_mtime_ns for n in ("r0", "one", "r2")}
    rows2 = batch.run_batch(manifest, out, "locate", options=LOCATE_OPTS, client=client)
    assert [r["status"] for r in rows2] == ["skipped", "skipped", "failed", "skipped"]
    assert rows2[0]["frames"] == "140"
    assert stamp == {n: (out / n / "track.csv").stat().st_mtime_ns for n in ("r0", "one", "r2")}


def _sequence(folder, T=16, seed=0):
    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True)
    H, W = 40, 48
    vis = rng.integers(0, 120, (T, H, W, 3), dtype=np.uint8)
    ac = rng.random((T, 10, 12)).astype(np.float32)
    gt = []
    for t in range(T):
        x = 8 + t + seed
        vis[t, 10:22, x:x + 12] = 230
        ac[t, 2:6, x // 4:x // 4 + 3] += 4
        gt.append(f"{x},10,12,12")
    np.save(folder / "visible.npy", vis)
    np.save(folder / "acoustic.npy", ac)
    (folder / "groundtruth.txt").write_text("\n".join(gt) + "\n")
    (folder / "meta.json").write_text(json.dumps({"fps_visible": 10.0, "fps_acoustic": 10.0}))


def test_batch_track_equals_single_command_and_cli(client, tmp_path):
    for i in range(2):
        _sequence(tmp_path / "seqs" / f"s{i}", seed=i)
    (tmp_path / "seqs" / "empty").mkdir()
    out = tmp_path / "out"
    addr = client.scheduler.address
    rc = cli_main(["batch", "track", os.fspath(tmp_path / "seqs" / "*"), "--out", os.fspath(out), "--scheduler", addr,
                   "--quiet", "--chunk", "5"])
    assert rc == 1  # one sequence failed
    idx = _index(out)
    assert idx["s0"]["status"] == idx["s1"]["status"] == "done" and idx["s0"]["frames"] == "16"
    assert idx["empty"]["status"] == "failed" and "visible" in idx["empty"]["error"]
    for i in range(2):
        seq, alone = tmp_path / "seqs" / f"s{i}", tmp_path / f"alone{i}"
        gt0 = (seq / "groundtruth.txt").read_text().splitlines()[0]
        argv = ["track", "--visible", os.fspath(seq / "visible.npy"), "--audio", os.fspath(seq / "acoustic.npy"),
                "--groundtruth", os.fspath(seq / "groundtruth.txt"), "--init", gt0, "--fps", "10",
                "--audio-fps", "10", "--chunk", "5", "--out", os.fspath(alone)]
        assert cli_main(argv) == 0
        assert sorted(os.listdir(out / f"s{i}")) == sorted(os.listdir(alone))
        for f in ("boxes.txt", "frames.csv"):
            assert (out / f"s{i}" / f).read_bytes() == (alone / f).read_bytes()
        assert _strip(json.loads((out / f"s{i}" / "metrics.json").read_text()), out) == \
            _strip(json.loads((alone / "metrics.json").read_text()), alone)


def test_batch_cli_usage_errors(tmp_path, capsys):
    rc = cli_main(["batch", "locate", os.fspath(tmp_path / "nothing-*.npy"), "--out", os.fspath(tmp_path / "o"),
                   "--f0", "100", "--half-width", "20"])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no recording matches" in err[0]
    bad = tmp_path / "m.csv"
    bad.write_text("file\nx.npy\n")
    assert cli_main(["batch", "locate", os.fspath(bad), "--out", os.fspath(tmp_path / "o")]) == 2
    assert "'recording'" in capsys.readouterr().err
    with pytest.raises(batch.InputError, match="column 'speed' is not a parameter"):
        batch.check_parameters("locate", {"f0": 1, "half_width": 1, "speed": 3})
    with pytest.raises(batch.InputError, match="whole batch"):
        batch.check_parameters("locate", {"f0": 1, "half_width": 1, "arch": "cpu"})
    assert batch.check_parameters("track", {"init": "1,2,3,4", "no-gate": None, "gate": "no", "compare": "vtm, vpf"}) \
        == {"init": [1.0, 2.0, 3.0, 4.0], "gate": False, "compare": ["vtm", "vpf"]}
    # a bad column is refused before anything runs, naming the manifest, the line and the column
    recs = tmp_path / "recs"
    recs.mkdir()
    np.save(recs / "r.npy", _recording(1, T=20))
    for header, cell, words in [("theta1", "abc", "line 3: column 'theta1' must be a number"),
                                ("speed", "3", "line 3: column 'speed' is not a parameter"),
                                ("video", "maybe", "line 3: column 'video' must be 1/0")]:
        m = tmp_path / f"m_{header}.csv"
        m.write_text(f"recording,name,{header}\nrecs/r.npy,a,\nrecs/r.npy,b,{cell}\n")
        out = tmp_path / f"o_{header}"
        assert cli_main(["batch", "locate", os.fspath(m), "--out", os.fspath(out), "--f0", "100",
                         "--half-width", "20"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and os.fspath(m) in err[0] and words in err[0], err
        assert not out.exists()


# --------------------------------------------------------------------------- failures
def _flaky_runner(recording, out_dir, marker_dir, **params):
    """Writes one file; kills its worker process the first time it sees a recording named *kill*."""
    marker = Path(marker_dir) / (Path(recording).name + ".attempt")
    with open(marker, "a") as f:
        f.write(f"{os.getpid()}\n")
    if "kill" in Path(recording).name and len(marker.read_text().splitlines()) == 1:
        (Path(out_dir) / "half-written.txt").write_text("partial")
        os._exit(1)  # the worker dies mid-task
    (Path(out_dir) / "result.txt").write_text(Path(recording).read_text())
    return {"frames": 1}


def test_worker_killed_mid_run_is_retried_without_loss_or_duplicates(client, tmp_path):
    recs = tmp_path / "recs"
    recs.mkdir()
    names = ["a", "kill-me", "b", "c"]
    for n in names:
        (recs / f"{n}.txt").write_text(f"content of {n}")
    marks = tmp_path / "marks"
    marks.mkdir()
    out = tmp_path / "out"
    n_workers = len(client.scheduler_info()["workers"])
    rows = batch.run_batch([os.fspath(recs / f"{n}.txt") for n in names], out, _flaky_runner,
                           options={"marker_dir": os.fspath(marks)}, client=client)
    assert [r["status"] for r in rows] == ["done"] * 4, rows
    attempts = (marks / "kill-me.txt.attempt").read_text().split()
    assert len(attempts) == 2 and attempts[0] != attempts[1]  # retried in another worker process
    for n in names:
        assert sorted(os.listdir(out / n)) == ["result.txt"]  # complete, the half-written attempt gone
        assert (out / n / "result.txt").read_text() == f"content of {n}"
    assert sorted(os.listdir(out)) == sorted(names + ["index.csv"])  # nothing under .partial left
    client.wait_for_workers(n_workers, timeout=60)  # the nanny restarted the killed worker


def _counting_runner(recording, out_dir, log):
    with open(log, "a") as f:
        f.write("run\n")
    (Path(out_dir) / "x.txt").write_text("x")
    return {"frames": 1}


def test_a_task_run_twice_writes_once(tmp_path):
    log = tmp_path / "log"
    rec = tmp_path / "r.txt"
    rec.write_text("r")
    rows = [batch.process_recording(_counting_runner, os.fspath(rec), "r", os.fspath(tmp_path / "out"),
                                    {"log": os.fspath(log)}) for _ in range(2)]
    assert [r["status"] for r in rows] == ["done", "done"]
    assert log.read_text() == "run\n"  # the second attempt found the recording complete
    assert os.listdir(tmp_path / "out" / "r") == ["x.txt"]
