"""The benchmark harness (:mod:`vibrotrack.bench`, `vibrotrack bench`).

A --quick run of every suite (of two on archs other than the CPU: see SUITES) on this session's
arch (in a worker process, as the harness always does), validated against the package's
schema.json. Benchmarks measure; these tests only check that the harness runs, records what it
should and renders it: no timing assertions.
"""

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from vibrotrack.bench import host, plots, records, report, runner, schema
from vibrotrack.pipeline.cli import main

from conftest import ARCH

BENCH = runner.BENCH_DIR

VARIANT_SOURCE = '''
from vibrotrack.bench.variants import register_variant
from vibrotrack.kernels import reference


@register_variant("move_max", "twin-copy")
def move_max_twin(frames, n, state=None):
    return reference.move_max(frames, n, state)
'''


#: On the CPU: every suite that runs by default, and the opt-in batch suite (Dask workers on the CPU),
#: all in one run of the harness (one host fingerprint, one worker per suite). The harness's code is
#: the same on every arch but for the arch its worker starts, and the kernels' parity on each arch is
#: the kernel tests' business, so on other archs (lavapipe runs the quick suites for minutes) the run
#: holds the two single-kernel suites: enough to show that the worker starts that arch and records it.
ON_CPU = ARCH == "cpu"
SUITES = runner.discover_suites(opt_in=False) if ON_CPU else ["iir", "window"]
BATCH = ON_CPU and importlib.util.find_spec("distributed") is not None


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory, taichi_arch):
    """A --quick run of every suite with a registered variant."""
    out = tmp_path_factory.mktemp("bench")
    variant = out / "my_variant.py"
    variant.write_text(VARIANT_SOURCE)
    suites = SUITES + (["batch"] if BATCH else [])
    run_doc, paths = runner.run(suites, [taichi_arch], quick=True, out=out / "run",
                                 variant_specs=[str(variant)], timeout=600, log=None)
    return run_doc, paths, suites


@pytest.mark.arch_independent
def test_discovers_suites_by_module():
    suites = runner.discover_suites()
    assert {"iir", "window"} <= set(suites)
    assert not {"runner", "worker", "variants", "records", "report", "host"} & set(suites)
    for known in ("vibration", "correlation", "acoustic", "fusion"):
        path = BENCH / f"{known}.py"
        assert (known in suites) == (path.is_file() and "\ndef run_suite(" in path.read_text())


def test_quick_run_validates(quick_run, taichi_arch):
    run_doc, paths, suites = quick_run
    assert run_doc["errors"] == [], run_doc["errors"]
    schema.validate(run_doc)
    on_disk = json.loads(Path(paths["json"]).read_text())
    schema.validate(on_disk)
    assert on_disk["kind"] == "bench-run" and on_disk["archs"] == [taichi_arch]
    assert sorted(d["suite"] for d in run_doc["documents"]) == sorted(suites)
    assert len(paths["suite_json"]) == len(suites)
    md = Path(paths["markdown"]).read_text()
    assert f"- host: {report.describe_host(on_disk['documents'][0]['machine']['host'])}" in md


@pytest.mark.parametrize("suite", SUITES)
def test_suite_document_validates(quick_run, taichi_arch, suite):
    run_doc, paths, _ = quick_run
    on_disk = json.loads(Path(paths["json"]).read_text())
    [path] = [p for p in paths["suite_json"] if Path(p).stem == suite]
    doc = json.loads(Path(path).read_text())
    schema.validate(doc)
    assert doc["suite"] == suite and doc["machine"]["arch"] == taichi_arch
    assert doc["machine"]["device"] and doc["machine"]["taichi"] and doc["machine"]["numpy"]
    fp = doc["machine"]["host"]  # the run's fingerprint, bandwidth included, in every document
    assert fp == on_disk["documents"][0]["machine"]["host"] and fp["memory_bandwidth_gbs"] > 0
    assert fp["vector_peak_gflops"] is None  # a quick run leaves the peak's probe out
    assert fp["cores"] == os.cpu_count() and fp["taichi"] == doc["machine"]["taichi"]
    assert doc["results"], f"{suite} produced no records"
    assert f"## {suite}" in Path(paths["markdown"]).read_text()


@pytest.mark.skipif(not BATCH, reason="Dask workers on the CPU (run once), with distributed installed")
def test_opt_in_batch_suite_runs_only_when_named(quick_run):
    assert "batch" in runner.discover_suites() and "batch" not in SUITES
    run_doc, _, _ = quick_run
    recs = next(d for d in run_doc["documents"] if d["suite"] == "batch")["results"]
    assert {(r["kernel"], r["impl"]) for r in recs} == {
        ("locate", "sequential"), ("locate", "dask-1"), ("locate", "dask-2"),
        ("tiled_feature", "dask-2-tiles"), ("tiled_feature", "one-process")}
    assert all(r["params"]["cluster_start_s"] > 0 for r in recs if r["impl"].startswith("dask-") and r["kernel"] == "locate")


@pytest.mark.parametrize("suite, kernels", [("iir", {"sosfilt_frames"}),
                                            ("window", {"move_max", "move_min", "move_mean"})])
def test_single_kernel_suites_measure_beside_reference(quick_run, suite, kernels):
    run_doc, _, _ = quick_run
    recs = next(d for d in run_doc["documents"] if d["suite"] == suite)["results"]
    assert {r["kernel"] for r in recs} == kernels
    for kernel in kernels:
        for size in {r["size"] for r in recs}:
            impls = {r["impl"] for r in recs if r["kernel"] == kernel and r["size"] == size}
            assert "taichi" in impls and "scipy" in impls, (kernel, size, impls)
    for r in recs:
        assert r["runs"] >= 5 and r["throughput"] > 0 and r["compile_s"] >= 0
        assert r["q1_s"] <= r["median_s"] <= r["q3_s"]
        assert r["pixels"] == eval(r["size"].replace("x", "*"))
        assert r["source"]


def test_registered_variant_is_measured_with_the_same_command(quick_run):
    run_doc, paths, _ = quick_run
    recs = next(d for d in run_doc["documents"] if d["suite"] == "window")["results"]
    var = [r for r in recs if r["impl"] == "twin-copy"]
    sizes = {r["size"] for r in recs if r["kernel"] == "move_max" and r["impl"] == "taichi"}
    assert var and {r["size"] for r in var} == sizes
    assert all(r["kernel"] == "move_max" and r["variant_of"] == "move_max" for r in var)
    assert all(r["source"].endswith("move_max_twin") for r in var)
    md = Path(paths["markdown"]).read_text()
    assert any("twin-copy" in line and "× scipy" in line for line in md.splitlines())


def test_markdown_and_plots(quick_run):
    run_doc, paths, suites = quick_run
    md = Path(paths["markdown"]).read_text()
    for suite in suites:
        assert f"## {suite}" in md
    assert "ours / reference" in md and "quick configuration" in md
    assert {Path(p).stem for p in paths["plots"]} >= {"iir", "window"}
    for p in paths["plots"]:
        assert Path(p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _fake_record(**over):
    timing = {"first_s": 0.5, "median_s": 0.01, "q1_s": 0.009, "q3_s": 0.012, "iqr_s": 0.003, "runs_s": [0.01] * 5}
    r = records.record("iir", "sosfilt_frames", "taichi", "64x64", timing, 8, "frames/s", {"n": 1}, pixels=4096)
    r.update(over)
    return r


def test_time_interleaved_alternates_the_calls(monkeypatch):
    """Every round calls each callable once, the order rotating; rounds go on until min_time."""
    clock = iter(np.arange(0.0, 1e4, 0.05))  # each timed call measures 0.05 s
    monkeypatch.setattr(records.time, "perf_counter", lambda: float(next(clock)))
    log = []
    fns = {name: (lambda name=name: log.append(name)) for name in "abc"}
    timing = records.time_interleaved(fns, repeats=5, warmup=1, sync=False)
    assert log[:3] == list("abc")  # the warm-up round
    rounds = [log[3 + 3 * i:6 + 3 * i] for i in range(5)]
    assert len(log) == 18 and all(sorted(r) == list("abc") for r in rounds)
    assert [r[0] for r in rounds] == list("abcab")  # no callable always follows the same one
    assert all(len(timing[n]["runs_s"]) == 5 and timing[n]["median_s"] == pytest.approx(0.05) for n in "abc")
    assert timing["b"]["interleaved"] == ["a", "c"]
    rec = records.record("correlation", "match_template", "taichi", "64x64", timing["a"], 1, "frames/s")
    assert rec["interleaved_with"] == ["b", "c"]
    assert schema.schema_errors(records.document("correlation", [rec])) == []
    log.clear()
    timing = records.time_interleaved({"a": fns["a"], "b": fns["b"]}, repeats=5, warmup=0, min_time=1.0, sync=False)
    assert len(timing["a"]["runs_s"]) == 10 and len(log) == 20  # 0.1 s a round, until 1.0 s


def test_schema_rejects_broken_documents():
    good = records.document("iir", [_fake_record()])
    assert schema.schema_errors(good) == []
    for bad_record in (_fake_record(runs=3), _fake_record(median_s=-1.0), _fake_record(pixels="many")):
        assert schema.schema_errors(records.document("iir", [bad_record]))
    missing = _fake_record()
    del missing["median_s"]
    assert schema.schema_errors(records.document("iir", [missing]))
    no_machine = dict(good)
    del no_machine["machine"]
    with pytest.raises(jsonschema.ValidationError):
        schema.validate(no_machine)
    no_host = json.loads(json.dumps(good))
    del no_host["machine"]["host"]
    assert schema.schema_errors(no_host)  # schema 2 records the host fingerprint
    assert schema.schema_errors({**no_host, "schema": 1}) == []  # documents written before it
    bad_isa = json.loads(json.dumps(good))
    bad_isa["machine"]["host"]["isa"] = "avx2"
    assert schema.schema_errors(bad_isa)


def test_vibration_table_has_seed_table1_layout():
    docs = []
    for arch in ("cpu", "vulkan"):
        recs = []
        for side in (64, 512, 3000):
            t = {"first_s": 1.0, "median_s": 0.001 * side / 64, "q1_s": 0.0, "q3_s": 0.002 * side / 64,
                 "iqr_s": 0.002 * side / 64, "runs_s": [0.0] * 5}
            for impl in ("taichi", "scipy"):
                recs.append(records.record("vibration", "VibrationFeature", impl, f"{side}x{side}", t, 4, "frames/s",
                                           pixels=side * side))
        doc = records.document("vibration", recs)
        doc["machine"]["arch"] = arch
        docs.append(doc)
    run_doc = {"schema": 1, "kind": "bench-run", "created": docs[0]["created"], "archs": ["cpu", "vulkan"],
               "suites": ["vibration"], "quick": False, "documents": docs, "errors": []}
    schema.validate(run_doc)
    table = report.vibration_table(run_doc).splitlines()
    assert table[0].split("|")[1:-1] == [" image size ", " 64×64 ", " 128×128 ", " 256×256 ", " 512×512 ",
                                         " 1024×1024 ", " 2048×2048 ", " 3000×3000 "]
    assert table[-2].startswith("| ms/frame, the vibration paper") and "| 10.47 |" in table[-2] and "| 157.38 |" in table[-2]
    assert table[-1].startswith("| frames/s, the vibration paper") and "| 96 |" in table[-1] and "| 6,143 |" in table[-1]
    assert sum(line.startswith("| frames/s, taichi (vulkan") for line in table) == 1
    assert sum(line.startswith("| ms/frame, scipy (reference, CPU, beside cpu") for line in table) == 1
    assert sum(line.startswith("| ms/frame, scipy (reference, CPU, beside vulkan") for line in table) == 1


def test_performance_page_is_written_only_when_asked(quick_run, tmp_path, monkeypatch):
    _, paths, _ = quick_run
    checkout = tmp_path / "checkout"  # stands in for the source tree
    (checkout / "docs").mkdir(parents=True)
    (checkout / "README.md").write_text("# front door\n")
    monkeypatch.setattr(runner, "source_checkout", lambda: checkout)
    page = checkout / "docs" / "performance.md"
    base = ["bench", "--from", str(paths["json"]), "--out", str(tmp_path / "r"), "--no-plot"]
    assert main(base) == 0 and not page.exists()
    assert main(base + ["--write-docs"]) == 0
    assert (checkout / "README.md").read_text() == "# front door\n"
    assert sorted(p.name for p in checkout.rglob("*")) == ["README.md", "docs", "performance.md"]
    text = page.read_text()
    fp = json.loads(Path(paths["json"]).read_text())["documents"][0]["machine"]["host"]
    assert text.startswith("# Performance") and "--write-docs" in text
    assert f"## Host: {fp['cpu_model']}" in text and "vector ISA" in text and "Taichi / LLVM" in text
    assert f"family {fp['cpu_family']}, model {fp['model']}" in text
    assert "### iir" in text and "### window" in text and "ours / fastest reference" in text
    other = tmp_path / "elsewhere.md"
    assert main(base + ["--write-docs", "--docs-file", str(other)]) == 0
    assert other.read_text().split("_\n", 1)[1] == text.split("_\n", 1)[1]  # the same page, but for its source link


def test_write_docs_without_a_checkout_says_so(quick_run, tmp_path, capsys, monkeypatch):
    _, paths, _ = quick_run
    monkeypatch.setattr(runner, "source_checkout", lambda: None)
    capsys.readouterr()
    assert main(["bench", "--from", str(paths["json"]), "--out", str(tmp_path), "--no-plot", "--write-docs"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no source checkout" in err[0] and "--docs-file" in err[0]
    assert not (tmp_path / "bench.md").exists()  # refused before anything ran


def test_parser_does_not_load_the_harness():
    code = ("import sys; from vibrotrack.pipeline.cli import build_parser; build_parser(); "
            "print(sorted(m for m in sys.modules if m.startswith('vibrotrack.bench')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


@pytest.mark.arch_independent
def test_host_fingerprint_from_cpuinfo_and_sysfs(tmp_path):
    cpuinfo = tmp_path / "cpuinfo"
    cpuinfo.write_text("processor\t: 0\nvendor_id\t: GenuineIntel\ncpu family\t: 6\nmodel\t\t: 85\n"
                       "model name\t: Test CPU @ 2.00GHz\nflags\t\t: fpu sse4_2 avx avx2 fma avx512f\n\n"
                       "processor\t: 1\nmodel name\t: second block\n")
    info = host.read_cpuinfo(cpuinfo)
    assert info["model name"] == "Test CPU @ 2.00GHz" and info["cpu family"] == "6" and info["model"] == "85"
    assert set(info["flags"].split()) >= {"avx2", "avx512f"}
    for i, (level, kind, size) in enumerate([(1, "Data", "32K"), (1, "Instruction", "32K"), (2, "Unified", "1024K")]):
        d = tmp_path / "cache" / f"index{i}"
        d.mkdir(parents=True)
        (d / "level").write_text(f"{level}\n")
        (d / "type").write_text(f"{kind}\n")
        (d / "size").write_text(f"{size}\n")
    assert host.read_caches(tmp_path / "cache") == {"L1d": "32K", "L1i": "32K", "L2": "1024K"}
    assert host.read_cpuinfo(tmp_path / "missing") == {} and host.read_caches(tmp_path / "missing") == {}
    fp = host.host_fingerprint()
    assert fp["cores"] == os.cpu_count() and isinstance(fp["isa"], list) and fp["memory_bandwidth_gbs"] is None
    assert set(fp["isa"]) <= set(host.ISA_FLAGS)
    other = {**fp, "isa": sorted(set(fp["isa"]) ^ {"avx512f"})}
    assert host.host_key(other) != host.host_key(fp)


def test_merge_runs_keeps_machines_apart(quick_run):
    import copy

    run_doc, _, _ = quick_run
    again = runner.merge_runs([run_doc, copy.deepcopy(run_doc)])
    assert len(again["documents"]) == len(run_doc["documents"])  # same suite, backend, machine: replaced
    other = copy.deepcopy(run_doc)
    for d in other["documents"]:
        d["machine"]["cpu"] = d["machine"]["device"] = d["machine"]["host"]["cpu_model"] = "Other CPU"
    both = runner.merge_runs([run_doc, other])
    schema.validate(both)
    assert len(both["documents"]) == 2 * len(run_doc["documents"])
    rows = [line for line in report.suite_table(both, "iir").splitlines() if line.startswith("| sosfilt_frames")]
    assert any("@ Other CPU" in line for line in rows) and any("@ Other CPU" not in line for line in rows)
    assert all("× scipy" in line for line in rows if "| taichi" in line)
    groups = report.split_by_host(both)  # a section per host: no ratio across hosts
    assert [fp["cpu_model"] for fp, _ in groups] == [run_doc["documents"][0]["machine"]["host"]["cpu_model"],
                                                     "Other CPU"]
    assert groups[1][1]["documents"] == other["documents"] and groups[0][1]["documents"] == run_doc["documents"]
    md = report.render_markdown(both).split("## Host: ")
    assert len(md) == 3 and md[2].startswith("Other CPU")
    for (_, sub), section in zip(groups, md[1:]):
        assert report.suite_table(sub, "iir") in section


@pytest.mark.arch_independent
def test_hosts_of_one_model_name_have_their_own_titles():
    zen3 = {"cpu_model": "AMD EPYC", "cpu_family": "25", "model": "1", "cores": 2}
    zen1 = {**zen3, "cpu_family": "23"}
    assert report.host_title(zen3) == "AMD EPYC (family 25 model 1), 2 cores"
    assert report.host_title(zen1) != report.host_title(zen3)
    assert report.host_title({"cpu_model": "Test CPU", "cores": 4}) == "Test CPU, 4 cores"


@pytest.mark.arch_independent
@pytest.mark.parametrize("argv, words", [
    (["bench", "nosuch", "--quick"], "no suite 'nosuch'"),
    (["bench", "iir", "--arch", "cpu,warp"], "unknown arch"),
    (["bench", "iir", "--sizes", "window=8"], "not one of the suites"),
    (["bench", "iir", "--sizes", "8;9"], "--sizes item"),
    (["bench", "iir", "--variant", "/nonexistent/v.py"], "no such file"),
    (["bench", "--from", "/nonexistent/bench.json"], "cannot read"),
])
def test_cli_errors_are_one_line(argv, words, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("vibrotrack bench: error:") and words in err[0], err


@pytest.mark.arch_independent
def test_parse_sizes():
    got = runner.parse_sizes(["64,128", "iir=640x480,8"], ["iir", "window"])
    assert got == {"iir": ["640x480", 8], "window": [64, 128]}
    assert runner.parse_sizes([], ["iir"]) == {"iir": None}
    assert records.square_sizes(["640x480", 8, "16"], None) == [(480, 640), (8, 8), (16, 16)]
    with pytest.raises(ValueError):
        records.square_sizes(["big"], None)


@pytest.mark.skipif(sys.platform == "darwin", reason="metal may initialise on macOS")
def test_backend_that_does_not_start_is_reported_not_fatal(tmp_path):
    run_doc, paths = runner.run(["iir"], ["metal"], quick=True, out=tmp_path, log=None, plot=False, timeout=120)
    assert run_doc["documents"] == []
    assert [e["arch"] for e in run_doc["errors"]] == ["metal"] and "metal" in run_doc["errors"][0]["error"]
    schema.validate(json.loads(Path(paths["json"]).read_text()))
    assert os.path.getsize(paths["markdown"]) > 0


@pytest.mark.arch_independent
def test_correlation_figure(tmp_path):
    """The correlation suite draws its own figure (speed relative to OpenCV), which the harness
    uses instead of its generic plot."""
    from vibrotrack.bench import correlation

    assert plots._suite_module("correlation").plot_records is correlation.plot_records
    assert plots._suite_module("vibration") is None  # no figure of its own: not imported to find out
    rows = []
    for size in ("160x120", "320x240"):
        for ch in (1, 3):
            for t in (16, 32):
                for kernel, batch in (("TemplateMatcher", None), ("TemplateMatcher", 8), ("match_template", None)):
                    for impl, ms in (("taichi", 1.0), ("opencv", 2.0)):
                        params = {"template": t, "channels": ch, **({"batch": batch} if batch else {})}
                        rows.append({"kernel": kernel, "impl": impl, "size": size, "params": params,
                                     "ms_per_item": ms, "arch": "cpu"})
    path = correlation.plot_records(rows, tmp_path / "correlation.png", "title")
    assert Path(path).stat().st_size > 10_000


@pytest.mark.skipif(not ON_CPU, reason="the probe starts Taichi on the CPU in a subprocess: once, in the cpu half")
def test_vector_peak_probe_measures_the_cpu():
    """The roofline's compute roof (left out of quick runs), measured as a full run does."""
    peak = host.measure_vector_peak()
    assert peak is not None and peak > 0.5
    assert host.host_fingerprint(bandwidth=True, peak=False)["vector_peak_gflops"] is None


@pytest.mark.arch_independent
@pytest.mark.parametrize("lo, hi, expected", [
    (1.0, 1e6, ["1", "10", "100", "1k", "10k", "100k", "1M"]),  # decades only: minor ticks unlabelled
    (141.0, 145.0, None),  # within a decade (one size): minor ticks labelled, each its own number
])
def test_throughput_axes_are_labelled_in_plain_numbers(lo, hi, expected):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot([10, 20], [lo, hi])
    ax.set_yscale("log")
    ax.set_ylim(lo, hi)
    ax.yaxis.set_major_formatter(plots._plain_log_formatter())
    ax.yaxis.set_minor_formatter(plots._plain_log_formatter())
    fig.canvas.draw()
    labels = [t.get_text() for t in ax.get_yticklabels(minor=False) + ax.get_yticklabels(minor=True)
              if t.get_text() and lo <= t.get_position()[1] <= hi]
    plt.close(fig)
    assert not any("$" in t or "e+" in t for t in labels), labels  # no mathtext, no exponents
    if expected is not None:
        assert labels == expected
    else:
        assert len(labels) >= 3 and len(set(labels)) == len(labels), labels
        assert all(lo <= float(t) <= hi for t in labels), labels


@pytest.mark.arch_independent
def test_vibration_peer_computes_the_feature_of_the_twin():
    """The whole-array float32 peer times the same work as the streaming twin: same K and G maps,
    and the same detections once the twin's warm-up is over, across chunks."""
    import scipy.signal as signal

    from vibrotrack.bench import vibration
    from vibrotrack.kernels import reference

    sos = signal.butter(2, [vibration.F0 - vibration.HW, vibration.F0 + vibration.HW], btype="bandpass",
                        fs=vibration.FS, output="sos")
    frames = vibration._frames(32, 300)
    twin = reference.VibrationFeature(sos, (32, 32), vibration.N0, vibration.NF, 30, 0.5)
    peer = vibration.WholeArrayFeature(sos, vibration.N0, vibration.NF, 30, 0.5)
    detected = 0
    for a, b in ((0, 120), (120, 300)):
        want = twin.process(frames[a:b], maps="all")
        K, G, count, cx, cy, box = peer.process(frames[a:b])
        np.testing.assert_allclose(K, np.stack([want.maps[i]["K"] for i in sorted(want.maps)]), atol=1e-4)
        np.testing.assert_allclose(G, np.stack([want.maps[i]["G"] for i in sorted(want.maps)]), rtol=1e-3, atol=1e-3)
        v = want.valid
        np.testing.assert_array_equal(count[v], want.count[v])
        np.testing.assert_allclose(cx[v], want.cx[v])
        np.testing.assert_allclose(cy[v], want.cy[v])
        np.testing.assert_array_equal(box[v], np.stack([want.x0, want.y0, want.x1, want.y1], axis=1)[v])
        detected += int(want.count[v].sum())
    assert detected > 0


@pytest.mark.arch_independent
def test_vibration_peer_shape_keeps_the_chunk_and_the_budget():
    """The references get ours' chunk length at every size, of the whole frame while it fits the
    pixel-frame budget and of a centred strip of whole rows beyond it; the record counts whole
    frames (strip frames times rows / n)."""
    from vibrotrack.bench import vibration

    for quick, budget in ((False, 2**21), (True, 2**19)):
        for n in (48, 64, 128, 256, 512, 1024, 2048):
            T = vibration._chunk_frames(n, quick)
            frames, rows = vibration.peer_shape(n, T, quick)
            assert frames == T and 1 <= rows <= n
            assert rows == n if n * n * T <= budget else frames * rows * n <= budget < frames * (rows + 1) * n
    assert vibration.peer_shape(512, 256, False) == (256, 16)
    assert vibration.peer_shape(2048, 256, False) == (256, 4)


@pytest.mark.arch_independent
def test_vibration_peer_on_a_strip_computes_the_strip_of_the_whole_frame():
    """What the strip's frames/s is scaled from: the peer's maps are pixel-wise, so a strip of rows
    gives the same K and G as those rows of the whole frame."""
    from vibrotrack.bench import vibration

    sos = vibration._sos()
    frames = vibration._frames(48, 200)
    strip = np.ascontiguousarray(frames[:, 20:28])
    whole = vibration.WholeArrayFeature(sos, vibration.N0, vibration.NF, 30, 0.5)
    part = vibration.WholeArrayFeature(sos, vibration.N0, vibration.NF, 30, 0.5)
    for a, b in ((0, 90), (90, 200)):
        K, G = whole.process(frames[a:b])[:2]
        k, g = part.process(strip[a:b])[:2]
        np.testing.assert_allclose(k, K[:, 20:28], rtol=1e-6, atol=1e-5)
        np.testing.assert_allclose(g, G[:, 20:28], rtol=1e-6, atol=1e-5)
        assert (G[:, 20:28] > 0).any()


@pytest.mark.arch_independent
def test_a_reference_of_shorter_chunks_is_flagged_and_ratios_round_cleanly():
    timing = {"median_s": 1.0, "iqr_s": 0.0, "q1_s": 1.0, "q3_s": 1.0, "runs_s": [1.0] * 5}
    ours = records.record("vibration", "VibrationFeature", "taichi", "512x512", timing, 256, "frames/s",
                          params={"chunk_frames": 256})
    short = records.record("vibration", "VibrationFeature", "scipy-f32", "512x512", timing, 8, "frames/s",
                           params={"chunk_frames": 8})
    strip = records.record("vibration", "VibrationFeature", "scipy-f32", "512x512", timing, 8, "frames/s",
                           params={"chunk_frames": 256, "strip_rows": 16})
    assert report.shorter_reference_chunk(ours, short) == 8
    assert report.shorter_reference_chunk(ours, strip) is None
    assert report.shorter_reference_chunk(ours, {"params": {}}) is None
    assert [report._ratio(x) for x in (0.0535, 413, 999.7, 12345)] == ["0.0535×", "413×", "1,000×", "12,345×"]
