"""The roofline of the performance page (:mod:`vibrotrack.bench.roofline`): synthetic records and
hosts, the fraction is the measured rate over the lower roof; the declared state size matches the
kernel's own buffers. Nothing here times anything."""

import numpy as np
import pytest

from vibrotrack.bench import host, report, roofline, vibration

HOST = {"cpu_model": "Test CPU", "cpu_family": "6", "model": "85", "cores": 2, "isa": ["avx2", "avx512f"],
        "caches": {"L2": "1024K"}, "taichi": "1.7.4", "llvm": "15", "memory_bandwidth_gbs": 5.0,
        "memory_bandwidth_all_cores_gbs": 8.0, "vector_peak_gflops": 100.0, "nominal_peak_gflops": 256.0,
        "load_average": 0.5}


def _record(suite="vibration", kernel="VibrationFeature", impl="taichi", size="512x512", median_s=0.1,
            items=256, pixels=512 * 512, params=None):
    params = params if params is not None else {"dtype": "uint8", "fs": 2000.0, "f0": 110.0, "half_width": 10.0,
                                                "sections": 2, "n0": 18, "nf": 72, "chunk_frames": items}
    return {"suite": suite, "kernel": kernel, "impl": impl, "size": size, "pixels": pixels, "params": params,
            "items_per_call": items, "unit": "frames/s", "median_s": median_s, "iqr_s": 0.01, "q1_s": median_s,
            "q3_s": median_s, "runs": 5, "throughput": items / median_s, "ms_per_item": 1e3 * median_s / items,
            "compile_s": 1.0, "source": None}


def _work(nbytes, ops):
    return lambda r: {"unit": "pixel-frame", "units_per_item": r["pixels"], "bytes": nbytes, "ops": ops}


@pytest.mark.arch_independent
def test_fraction_is_rate_over_the_lower_roof():
    r = _record(median_s=0.2, items=100, pixels=1000)
    rate = 100 * 1000 / 0.2
    # memory-bound: 8 GB/s / 16 B = 0.5 G units/s beats 100 GFLOP/s / 10 ops = 10 G units/s
    (row,) = roofline.roofline_rows([r], HOST, work_of=_work(16, 10))
    assert row["bound"] == "memory"
    assert row["roof"] == pytest.approx(8e9 / 16)
    assert row["fraction"] == pytest.approx(rate / (8e9 / 16))
    # compute-bound: 1000 ops a unit
    (row,) = roofline.roofline_rows([r], HOST, work_of=_work(1, 1000))
    assert row["bound"] == "compute"
    assert row["fraction"] == pytest.approx(rate / (100e9 / 1000))


@pytest.mark.arch_independent
def test_references_and_undeclared_records_have_no_row():
    rows = roofline.roofline_rows([_record(impl="scipy"), _record(impl="scipy-f32"), _record(suite="nosuchsuite")],
                                  HOST)
    assert rows == []


@pytest.mark.arch_independent
def test_one_thread_bandwidth_when_all_cores_not_measured_and_no_roof_without_limits():
    host = {**HOST, "memory_bandwidth_all_cores_gbs": None}
    (row,) = roofline.roofline_rows([_record()], host, work_of=_work(10, 1))
    assert row["memory_roof"] == pytest.approx(5e9 / 10)
    bare = {k: v for k, v in HOST.items() if "bandwidth" not in k and "peak" not in k}
    (row,) = roofline.roofline_rows([_record()], bare, work_of=_work(10, 1))
    assert row["roof"] is None and row["fraction"] is None
    assert "| – | – |" in roofline.roofline_table([_record()], bare, work_of=_work(10, 1))


@pytest.mark.arch_independent
def test_vibration_declaration():
    r = _record(items=64)
    w = vibration.roofline_work(r)
    state = vibration.state_bytes(1, 2, 18, 72)
    # 512 x 512 uint8 fills whole groups of lanes, but its frames (64 pages) are copied into padded rows
    assert w["bytes"] == pytest.approx(3 + 2 * state / 64)
    odd = vibration.roofline_work(_record(items=64, size="501x499", pixels=501 * 499))  # a padded last group
    assert odd["bytes"] == pytest.approx(3 + 2 * state / 64)
    vga = vibration.roofline_work(_record(items=64, size="640x480", pixels=640 * 480))  # read in place
    assert vga["bytes"] == pytest.approx(1 + 2 * state / 64)
    both = vibration.roofline_work(_record(items=64, size="32767x1", pixels=32767))  # both paddings, one copy
    assert both["bytes"] == pytest.approx(3 + 2 * state / 64)
    longer = vibration.roofline_work(_record(items=256))
    assert longer["bytes"] < w["bytes"] and longer["ops"] == w["ops"]
    assert vibration.roofline_work(_record(kernel="WholeArrayFeature")) is None


@pytest.mark.arch_independent
def test_performance_page_has_the_roofline():
    ours = _record(median_s=0.1, items=256)
    run_doc = {"created": "2026-01-01T00:00:00Z", "command": "vibrotrack bench", "archs": ["cpu"],
               "suites": ["vibration"], "quick": False, "host": {"platform": "Linux"}, "errors": [], "notes": [],
               "documents": [{"suite": "vibration", "machine": {"arch": "cpu", "device": "Test CPU", "host": HOST,
                                                                 "cpu": "Test CPU"},
                              "results": [ours, _record(impl="scipy", median_s=20.0, items=8)]}]}
    page = report.render_performance_page(run_doc)
    assert "### Roofline" in page
    (row,) = roofline.roofline_rows([ours], HOST)
    line = next(ln for ln in page.splitlines() if ln.startswith("| vibration | VibrationFeature | 512x512"))
    assert f"| {100 * row['fraction']:.3g} % | {row['bound']} |" in line
    assert row["fraction"] == pytest.approx(256 * 512 * 512 / 0.1 / min(8e9 / row["bytes"], 100e9 / row["ops"]))


@pytest.mark.arch_independent
def test_merged_runs_take_each_suites_limits_from_its_own_run():
    """Two runs on one host measured its bandwidth differently: each suite's fraction is of the limits
    measured beside it, not of the other run's."""
    ours = _record(median_s=0.1, items=256)
    other = {**HOST, "memory_bandwidth_all_cores_gbs": 4.0, "vector_peak_gflops": 50.0}
    docs = [{"suite": "fusion", "machine": {"arch": "cpu", "device": "Test CPU", "host": other, "cpu": "Test CPU"},
             "results": [_record(suite="fusion", kernel="FusionTracker")]},
            {"suite": "vibration", "machine": {"arch": "cpu", "device": "Test CPU", "host": HOST, "cpu": "Test CPU"},
             "results": [ours]}]
    run_doc = {"created": "2026-01-01T00:00:00Z", "command": "vibrotrack bench", "archs": ["cpu"],
               "suites": ["vibration", "fusion"], "quick": False, "host": {"platform": "Linux"}, "errors": [],
               "notes": [], "documents": docs}
    page = report.render_performance_page(run_doc)
    assert page.count("### Roofline") == 1
    assert "memory 8 GB/s" in page and "memory 4 GB/s" not in page  # the fusion suite declares no work
    (row,) = roofline.roofline_rows([ours], HOST)
    line = next(ln for ln in page.splitlines() if ln.startswith("| vibration | VibrationFeature | 512x512"))
    assert f"| {100 * row['fraction']:.3g} % |" in line


def test_declared_state_is_the_kernels_state(taichi_arch):
    if taichi_arch != "cpu":
        pytest.skip("the fused kernel's state layout is the CPU path's")
    import scipy.signal as signal

    from vibrotrack import kernels

    sos = signal.butter(2, [100, 120], btype="bandpass", fs=2000, output="sos")
    for dtype in (np.uint8, np.float32):
        feat = kernels.VibrationFeature(sos, (8, 16), 18, 72, 30, 0.5)
        feat.process(np.zeros((4, 8, 16), dtype))
        st = feat._state
        names = ("zi", "wx", "wg", "wm", "wk", "px", "pg", "lane")
        nbytes = sum(np.asarray(st[k]).nbytes for k in names)
        assert nbytes / (st["G"] * st["L"]) == vibration.state_bytes(np.dtype(dtype).itemsize, 2, 18, 72)


@pytest.mark.arch_independent
def test_nominal_peak_counts_zen1_as_128_bit():
    avx2 = ["sse4_2", "avx", "avx2", "fma"]
    assert host.nominal_peak(avx2, 2, "2000", "AuthenticAMD", "25", "1") == 128.0  # Zen 3: 8 lanes
    assert host.nominal_peak(avx2, 2, "2000", "AuthenticAMD", "23", "1") == 64.0  # Zen 1: two halves
    assert host.nominal_peak(avx2, 2, "2000", "AuthenticAMD", "23", "49") == 128.0  # Zen 2 (0x31)
    assert host.nominal_peak(avx2 + ["avx512f"], 2, "2000", "GenuineIntel", "6", "85") == 256.0
    assert host.nominal_peak(avx2, 2, None) is None


@pytest.mark.arch_independent
def test_correlation_work_follows_the_method():
    """The FFT path's operations are its transforms' (they do not grow with the template), the
    direct path's the direct sum's; at 640x480 a frame's transforms are N0 x N1 = 512 x 384."""
    from vibrotrack.bench import correlation

    def work(method, t, channels=1):
        rec = {"params": {"template": t, "channels": channels, "dtype": "uint8", "method": method},
               "size": "640x480"}
        return correlation.roofline_work(rec)

    outputs = (480 - 16 + 1) * (640 - 16 + 1)
    rows = (480 + 465) * 5 * 384 * np.log2(384)
    cols = 384 * 2 * 5 * 512 * np.log2(512)
    assert work("fft", 16)["ops"] == pytest.approx((rows + cols + 6 * 512 * 384) / outputs + 10)
    assert work("fft", 16, channels=3)["ops"] == pytest.approx(3 * work("fft", 16)["ops"])
    assert work("fft", 128)["ops"] < 2 * work("fft", 16)["ops"]  # fewer outputs, the same transforms
    assert work("direct", 16)["ops"] == 2 * 16 * 16 + 10
    assert work("direct", 128)["ops"] == 2 * 128 * 128 + 10
