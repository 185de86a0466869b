"""The benchmark harness (bench/harness.py, `vibrotrack bench`).

A --quick run of every suite in bench/ on this session's arch (in a worker process, as the harness
always does), validated against bench/schema.json. Benchmarks measure; these tests only check
that the harness runs, records what it should and renders it: no timing assertions.
"""

import json
import os
import sys
from pathlib import Path

import jsonschema
import pytest

from vibrotrack.pipeline.cli import main

BENCH = Path(__file__).resolve().parents[1] / "bench"
if str(BENCH) not in sys.path:
    sys.path.insert(0, str(BENCH))
import _common  # noqa: E402
import harness  # noqa: E402

VARIANT_SOURCE = '''
from variants import register_variant
from vibrotrack.kernels import reference


@register_variant("move_max", "twin-copy")
def move_max_twin(frames, n, state=None):
    return reference.move_max(frames, n, state)
'''


OWN_SUITES = ["iir", "window"]
#: the other areas' suites, each run on its own below (so that --durations shows what each costs)
OTHER_SUITES = [s for s in harness.discover_suites() if s not in OWN_SUITES]


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory, taichi_arch):
    """A --quick run of the single-kernel suites with a registered variant."""
    out = tmp_path_factory.mktemp("bench")
    variant = out / "my_variant.py"
    variant.write_text(VARIANT_SOURCE)
    run_doc, paths = harness.run(OWN_SUITES, [taichi_arch], quick=True, out=out / "run",
                                 variant_specs=[str(variant)], timeout=240, log=None)
    return run_doc, paths, OWN_SUITES


def test_discovers_suites_by_module():
    suites = harness.discover_suites()
    assert {"iir", "window"} <= set(suites)
    assert not {"harness", "variants", "_common"} & set(suites)
    for known in ("vibration", "correlation", "acoustic", "fusion"):
        path = BENCH / f"{known}.py"
        assert (known in suites) == (path.is_file() and "\ndef run_suite(" in path.read_text())


def _check_run(run_doc, paths, suites, arch):
    assert run_doc["errors"] == [], run_doc["errors"]
    harness.validate(run_doc)
    on_disk = json.loads(Path(paths["json"]).read_text())
    harness.validate(on_disk)
    assert on_disk["kind"] == "bench-run" and on_disk["archs"] == [arch]
    assert sorted(d["suite"] for d in run_doc["documents"]) == sorted(suites)
    for p in paths["suite_json"]:
        doc = json.loads(Path(p).read_text())
        harness.validate(doc)
        assert doc["machine"]["arch"] == arch
        assert doc["machine"]["device"] and doc["machine"]["taichi"] and doc["machine"]["numpy"]
        assert doc["results"], f"{doc['suite']} produced no records"
    md = Path(paths["markdown"]).read_text()
    for suite in suites:
        assert f"## {suite}" in md


def test_own_suites_run_and_validate(quick_run, taichi_arch):
    run_doc, paths, suites = quick_run
    _check_run(run_doc, paths, suites, taichi_arch)


@pytest.mark.parametrize("suite", OTHER_SUITES)
def test_other_suites_quick_run_validates(suite, taichi_arch, tmp_path):
    run_doc, paths = harness.run([suite], [taichi_arch], quick=True, out=tmp_path, timeout=600, log=None,
                                 plot=False)
    _check_run(run_doc, paths, [suite], taichi_arch)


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
    r = _common.record("iir", "sosfilt_frames", "taichi", "64x64", timing, 8, "frames/s", {"n": 1}, pixels=4096)
    r.update(over)
    return r


def test_schema_rejects_broken_documents():
    good = _common.document("iir", [_fake_record()])
    assert harness.schema_errors(good) == []
    for bad_record in (_fake_record(runs=3), _fake_record(median_s=-1.0), _fake_record(pixels="many")):
        assert harness.schema_errors(_common.document("iir", [bad_record]))
    missing = _fake_record()
    del missing["median_s"]
    assert harness.schema_errors(_common.document("iir", [missing]))
    no_machine = dict(good)
    del no_machine["machine"]
    with pytest.raises(jsonschema.ValidationError):
        harness.validate(no_machine)


def test_vibration_table_has_seed_table1_layout():
    docs = []
    for arch in ("cpu", "vulkan"):
        recs = []
        for side in (64, 512, 3000):
            t = {"first_s": 1.0, "median_s": 0.001 * side / 64, "q1_s": 0.0, "q3_s": 0.002 * side / 64,
                 "iqr_s": 0.002 * side / 64, "runs_s": [0.0] * 5}
            for impl in ("taichi", "scipy"):
                recs.append(_common.record("vibration", "VibrationFeature", impl, f"{side}x{side}", t, 4, "frames/s",
                                           pixels=side * side))
        doc = _common.document("vibration", recs)
        doc["machine"]["arch"] = arch
        docs.append(doc)
    run_doc = {"schema": 1, "kind": "bench-run", "created": docs[0]["created"], "archs": ["cpu", "vulkan"],
               "suites": ["vibration"], "quick": False, "documents": docs, "errors": []}
    harness.validate(run_doc)
    table = harness.vibration_table(run_doc).splitlines()
    assert table[0].split("|")[1:-1] == [" image size ", " 64×64 ", " 128×128 ", " 256×256 ", " 512×512 ",
                                         " 1024×1024 ", " 2048×2048 ", " 3000×3000 "]
    assert table[-2].startswith("| ms/frame, the vibration paper") and "| 10.47 |" in table[-2] and "| 157.38 |" in table[-2]
    assert table[-1].startswith("| frames/s, the vibration paper") and "| 96 |" in table[-1] and "| 6,143 |" in table[-1]
    assert sum(line.startswith("| frames/s, taichi (vulkan") for line in table) == 1
    assert sum(line.startswith("| ms/frame, scipy (reference, CPU, beside cpu") for line in table) == 1
    assert sum(line.startswith("| ms/frame, scipy (reference, CPU, beside vulkan") for line in table) == 1


def test_readme_is_regenerated_between_markers_only(quick_run, tmp_path, capsys):
    _, paths, _ = quick_run
    readme = tmp_path / "README.md"
    before, after = "# x\n\n## Performance\n\nintro\n\n", "\n\n### Vibration feature\n\nkept\n"
    readme.write_text(before + f"{harness.README_START}\nold\n{harness.README_END}" + after)
    argv = ["bench", "--from", str(paths["json"]), "--out", str(tmp_path / "r"), "--no-plot", "--readme",
            "--readme-file", str(readme)]
    assert main(argv) == 0
    text = readme.read_text()
    assert text.startswith(before + harness.README_START) and text.endswith(harness.README_END + after)
    assert "old" not in text and "#### Harness: iir" in text and "#### Harness: window" in text
    assert main(argv) == 0 and readme.read_text() == text
    readme.write_text("# no markers\n")
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "markers" in err[0]


def test_merge_runs_keeps_machines_apart(quick_run):
    import copy

    run_doc, _, _ = quick_run
    again = harness.merge_runs([run_doc, copy.deepcopy(run_doc)])
    assert len(again["documents"]) == len(run_doc["documents"])  # same suite, backend, machine: replaced
    other = copy.deepcopy(run_doc)
    for d in other["documents"]:
        d["machine"]["cpu"] = d["machine"]["device"] = "Other CPU"
    both = harness.merge_runs([run_doc, other])
    harness.validate(both)
    assert len(both["documents"]) == 2 * len(run_doc["documents"])
    rows = [line for line in harness.suite_table(both, "iir").splitlines() if line.startswith("| sosfilt_frames")]
    assert any("@ Other CPU" in line for line in rows) and any("@ Other CPU" not in line for line in rows)
    assert all("× scipy" in line for line in rows if "| taichi" in line)


@pytest.mark.parametrize("argv, words", [
    (["bench", "nosuch", "--quick"], "no suite 'nosuch'"),
    (["bench", "--bench-dir", "/nonexistent/bench"], "no harness.py"),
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


def test_parse_sizes():
    got = harness.parse_sizes(["64,128", "iir=640x480,8"], ["iir", "window"])
    assert got == {"iir": ["640x480", 8], "window": [64, 128]}
    assert harness.parse_sizes([], ["iir"]) == {"iir": None}
    assert _common.square_sizes(["640x480", 8, "16"], None) == [(480, 640), (8, 8), (16, 16)]
    with pytest.raises(ValueError):
        _common.square_sizes(["big"], None)


@pytest.mark.skipif(sys.platform == "darwin", reason="metal may initialise on macOS")
def test_backend_that_does_not_start_is_reported_not_fatal(tmp_path):
    run_doc, paths = harness.run(["iir"], ["metal"], quick=True, out=tmp_path, log=None, plot=False, timeout=120)
    assert run_doc["documents"] == []
    assert [e["arch"] for e in run_doc["errors"]] == ["metal"] and "metal" in run_doc["errors"][0]["error"]
    harness.validate(json.loads(Path(paths["json"]).read_text()))
    assert os.path.getsize(paths["markdown"]) > 0


def test_correlation_figure(tmp_path):
    """The correlation suite draws its own figure (speed relative to OpenCV), which the harness
    uses instead of its generic plot."""
    import correlation

    assert harness._suite_module("correlation").plot_records is correlation.plot_records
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
