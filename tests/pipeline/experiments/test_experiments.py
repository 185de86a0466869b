"""`vibrotrack experiments`: a tiny configuration end to end, and the command line's checks.

Run in the cpu pass of the suite only: the experiments call the same pipeline on every arch, the
kernels under it are compared with their twins on each arch in tests/kernels, and on lavapipe this
module took about 47 s of a cold run (measured while the host also ran the cpu half).
"""

import json
from dataclasses import replace

import numpy as np
import pytest

from vibrotrack.pipeline import experiments as ex
from vibrotrack.pipeline.errors import InputError
from vibrotrack.pipeline.experiments.config import FAN_PARAMS
from vibrotrack.pipeline.experiments.multicopter import trimmed_centroid
from vibrotrack.pipeline.experiments.vibration import region_stats

from conftest import ARCH

pytestmark = [pytest.mark.skipif(ARCH != "cpu", reason="the experiments run once, in the cpu pass of the suite"),
              # the fusion experiment tracks a 320 x 240 RGB sequence as README's examples do (tests/test_docs.py):
              # on one worker, the correlation forms of that geometry compile once (see tests/conftest.py)
              pytest.mark.xdist_group("av-drone-320x240")]


def _micro():
    # smaller still than the CLI's --tiny: a few settings of the experiments that exercise every code path
    return replace(ex.make_config("tiny"), fan_size=40, fan_duration=0.11, moving_duration=0.12, mc_size=96,
                   mc_duration=0.16, rps=(37, 44), n_panels=1, av_frames=4, av_duration=0.5,
                   av_sequences=("av-drone",))


@pytest.fixture(scope="module")
def micro_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("experiments")
    results = ex.run_experiments(_micro(), out, only=["rotation", "multicopter-trees", "av"])
    return out, results


def test_report_and_files(micro_run):
    out, results = micro_run
    report = (out / "REPORT.md").read_text()
    for heading in ("## Summary", "## §3.5 Rotation speed", "## §4.1 Multicopter",
                    "## The fusion paper", "## Run time"):
        assert heading in report, heading
    # every figure the report links exists and is a PNG
    links = [ln.split("](")[1].rstrip(")") for ln in report.splitlines() if ln.startswith("![")]
    assert links
    for name in links:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    doc = json.loads((out / "experiments.json").read_text())
    assert set(doc["results"]) == {"rotation", "multicopter-trees", "av"}
    assert doc["config"]["fan_size"] == 40 and doc["wall_s"] > 0
    for name, r in results.items():
        assert not r.get("error"), (name, r.get("error"))
    assert (out / "rotation.csv").exists() and (out / "multicopter-trees_trackers.csv").exists()
    assert not list(out.rglob("*.npy"))  # the synthetic sequences are not left in the report folder


def test_numbers_are_measured(micro_run):
    out, results = micro_run
    rot = {r["value"]: r for r in results["rotation"]["rows"]}
    # 37 rps (111 Hz) is in the 100-120 Hz band: the centre fan is extracted; 44 rps (132 Hz) is not
    assert rot[37]["count"] > 0 and rot[37]["ratio"] > FAN_PARAMS["theta2"]
    assert rot[44]["count"] < rot[37]["count"]
    assert results["rotation"]["band_rps"] == [37, 37]
    report = (out / "REPORT.md").read_text()
    # the paper's numbers sit beside ours, ours are the measured ones
    assert "33-41 rps" in report
    assert f"{rot[37]['count']:.0f}" in report
    mc = results["multicopter-trees"]
    assert mc["summary"]["detected_fraction"] > 0.5
    assert mc["summary"]["err_median"] < 6.0
    assert "mil" in [t["tracker"] for t in mc["trackers"]]
    ratios = [r["ratio"] for r in results["rotation"]["rows"] if r["count"] > 0]
    assert all(0.5 < x < 1.5 for x in ratios)


def test_av_tables(micro_run):
    out, results = micro_run
    av = results["av"]
    if av.get("skipped"):
        pytest.skip(av["skipped"])
    if "av-drone" not in av.get("results", {}):
        pytest.fail(f"av-drone did not run: {av.get('failed')}")
    r = av["results"]["av-drone"]
    for nm in ("fusion", "vtm", "vpf", "mil", "camshift"):
        assert np.isfinite(r[nm]["rspev"]) and 0 <= r[nm]["fmv"] <= 1
    w = np.asarray(r["fusion"]["weights"])
    assert np.allclose(w.sum(axis=1), 1.0)
    report = (out / "REPORT.md").read_text()
    assert "Table 3: RSPEV" in report and "Table 4: F-measure" in report
    assert "13.24" in report and "0.81" in report  # the paper's numbers beside ours
    assert f"{r['fusion']['rspev']:.2f}" in report


def test_region_stats_on_a_known_mask():
    V = np.zeros((20, 30), bool)
    V[5:9, 10:20] = True  # 4 x 10 block
    maps = {"V": V, "K": np.full(V.shape, 50.0, np.float32), "G": np.full(V.shape, 40.0, np.float32),
            "ratio": np.full(V.shape, 0.8, np.float32)}
    region = np.zeros_like(V)
    region[:, :15] = True
    st = region_stats(maps, region)
    assert st["count"] == 20 and st["count_outside"] == 20
    assert st["width"] == 5 and st["height"] == 4
    assert st["K"] == pytest.approx(50.0) and st["ratio"] == pytest.approx(0.8)
    assert st["minor"] < st["major"]
    empty = region_stats({**maps, "V": np.zeros_like(V)}, region)
    assert empty["count"] == 0 and np.isnan(empty["ratio"])


def test_trimmed_centroid_ignores_stray_pixels():
    xs = np.array([10.0, 11, 12, 10, 11, 12, 90])
    ys = np.array([20.0, 20, 20, 22, 22, 22, 5])
    assert trimmed_centroid(xs, ys, 8) == pytest.approx((11.0, 21.0))
    assert xs.mean() > 20  # the plain mean is pulled off by the stray pixel


def test_report_cites_no_path_outside_the_repository(micro_run):
    out, _ = micro_run
    report = (out / "REPORT.md").read_text()
    for word in ("SPEC", "seed", "synth_hfr.py", "synth_av.py"):
        assert word not in report, word
    assert "Pixel-Level and Robust Vibration Source Sensing" in report
    assert "Visual Object Tracking by Fusion of Audio Imaging" in report


def test_cli_rejects_bad_input(capsys):
    from vibrotrack.pipeline.cli import main

    with pytest.raises(SystemExit):
        main(["experiments", "--only", "nonsense", "--out", "x"])
    assert "invalid choice" in capsys.readouterr().err
    with pytest.raises(InputError):
        ex.make_config("huge")
    with pytest.raises(InputError, match="unknown experiment"):
        ex.run_experiments(_micro(), "/tmp/unused-experiments-out", only=["nope"])


def test_a_partial_run_never_replaces_a_report_of_another_configuration(micro_run, tmp_path):
    out, _ = micro_run
    for name in ("experiments.json", "REPORT.md"):
        (tmp_path / name).write_bytes((out / name).read_bytes())
    before = (tmp_path / "REPORT.md").read_bytes()
    with pytest.raises(InputError, match=r"experiments\.json: its report \(multicopter-trees, av\) was made "
                                         r"with another configuration \(field seed: 0, here 1\)"):
        ex.run_experiments(replace(_micro(), seed=1), tmp_path, only=["rotation"])
    assert (tmp_path / "REPORT.md").read_bytes() == before


def test_av_reports_the_adaptive_rule_beside_the_paper_rule(micro_run):
    out, results = micro_run
    res = results["av"]["results"]["av-drone"]
    assert {"fusion", "adaptive fusion (ours)", "acoustic-tm"} <= set(res)
    report = (out / "REPORT.md").read_text()
    assert "| adaptive fusion (ours) |" in report  # in the beyond-the-paper table, not in Tables 3-4
    tables = report.split("**Beyond the paper (ours)**")[0].split("## The fusion paper")[1]
    assert not [ln for ln in tables.splitlines() if ln.startswith("| adaptive")]  # Tables 3-4: the paper's rule
    assert (out / "av_drone_adaptive_weights.png").read_bytes()[:4] == b"\x89PNG"


def test_fusion_goals_experiment(tmp_path):
    cfg = _micro()
    results = ex.run_experiments(cfg, tmp_path, only=["fusion-goals"])
    r = results["fusion-goals"]
    assert not r.get("error"), r.get("error")
    names = [row["name"] for row in r["rows"]]
    assert names == [f"stress-{c} seed 0" for c in cfg.goal_conditions]
    report = (tmp_path / "REPORT.md").read_text()
    assert "## Beyond the fusion paper" in report
    verdicts = [ln for ln in report.splitlines() if ln.startswith("| stress-")]
    assert len(verdicts) == len(names)
    met = sum(ln.rstrip().endswith("| met | met |") for ln in verdicts)
    assert r["met"] == met and f"**{met} of {len(names)}**" in report
    with open(tmp_path / "fusion_goals.csv") as f:
        assert len(f.readlines()) == 1 + 4 * len(names)  # header, then one row per sequence and tracker
