"""`vibrotrack warmup` and the cold-start report of `demo` / `locate` (the first result apart from the rate)."""

import pytest

from vibrotrack.pipeline import InputError, warm_up
from vibrotrack.pipeline.cli import build_parser, main
from vibrotrack.pipeline.vibration.demo import DEMO_FPS, DEMO_LOCATE
from vibrotrack.pipeline.vibration.folder import rate_text
from vibrotrack.pipeline.vibration.localizer import VibrationLocalizer
from vibrotrack.pipeline.warmup import LOCATE_DTYPES, TRACK_DTYPES, WARMUP_STEPS, warmup_plan


def test_plan_names_one_group_per_kernel_variant():
    plan = warmup_plan()
    names = [name for name, _ in plan]
    assert [n.split(":")[0].split(" ")[0] for n in names] == (
        ["demo"] + ["locate"] * len(LOCATE_DTYPES) + ["track"] * 2 * len(TRACK_DTYPES) + ["acoustic"])
    assert len(set(names)) == len(names) and all(callable(run) for _, run in plan)
    demo = VibrationLocalizer(DEMO_FPS, **DEMO_LOCATE)
    assert f"n0 = {demo.n0}, nf = {demo.nf}" in names[0] and "uint8" in names[0]
    assert any("RGB float32" in n and "frames 640x480, template 40x32" in n for n in names)


def test_plan_compiles_locate_windows_for_the_given_rate():
    loc = VibrationLocalizer(1000.0, 80.0, 8.0, order=3)
    names = [n for n, _ in warmup_plan(["locate"], locate={"fps": 1000.0, "f0": 80.0, "order": 3})]
    assert len(names) == len(LOCATE_DTYPES)
    assert all(f"3 sections, n0 = {loc.n0}, nf = {loc.nf}" in n and "1000 fps" in n for n in names)
    assert [n for n, _ in warmup_plan("track", track_frame_size=(320, 240), track_template_size=(16, 24))][0] \
        .endswith("frames 320x240, template 16x24")


@pytest.mark.parametrize("kwargs, words", [
    ({"only": ["demo", "nope"]}, "only must name steps among demo"),
    ({"only": ""}, "got none"),
    ({"only": ["track"], "track_template_size": (700, 20)}, "must fit in the frame"),
    ({"only": ["locate"], "locate": {"f0": 1500.0}}, "Nyquist"),
])
def test_bad_requests_are_refused_before_compiling(kwargs, words):
    with pytest.raises(InputError, match=words):
        warm_up(progress=False, **kwargs)


def test_warm_up_returns_the_groups_it_ran():
    seen = []
    steps = warm_up(only=["demo"], progress=False, on_step=lambda *s: seen.append(s))
    assert [n for n, _ in steps] == [n for n, _ in warmup_plan(["demo"])]
    assert steps == seen and all(s > 0 for _, s in steps)


def test_cli_parses_and_reports(capsys):
    args = build_parser().parse_args(["warmup", "--only", "locate,track", "--fps", "1000", "--f0", "80",
                                      "--frame-size", "320x240", "--no-progress"])
    assert args.only == "locate,track" and args.fps == "1000" and args.progress is False
    assert build_parser().parse_args(["warmup"]).only == ",".join(WARMUP_STEPS)
    assert main(["warmup", "--only", "demo", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "demo: vibration feature" in out and "1 kernel groups ready on" in out
    assert main(["warmup", "--only", "nope"]) == 2
    err = capsys.readouterr().err
    assert "vibrotrack warmup: error: only must name steps" in err and len(err.strip().splitlines()) == 1
    assert main(["warmup", "--frame-size", "640", "--only", "track"]) == 2
    assert "--frame-size must be two numbers" in capsys.readouterr().err


def test_rate_text_names_compilation_only_when_the_first_result_is_late():
    late = rate_text({"first_result": {"seconds": 10.0, "frames": 256}, "frames_per_second": 1000.0})
    assert late.startswith("first result (256 frames) after 10.0 s, about 9.7 s of it most likely kernel compilation")
    assert "`vibrotrack warmup`" in late and late.endswith("then 1000 frames/s (reading, computing and writing)")
    for seconds, rate in ((0.5, 1000.0), (20.0, 25.0)):  # on time; late by 9.8 s, less than half of it
        prompt = rate_text({"first_result": {"seconds": seconds, "frames": 256}, "frames_per_second": rate})
        assert "compilation" not in prompt and f"then {rate:.0f} frames/s" in prompt
    single = rate_text({"first_result": {"seconds": 10.0, "frames": 75}, "frames_per_second": None})
    assert "including any kernel compilation" in single and "then" not in single
    assert rate_text({"first_result": None, "frames_per_second": None}) == "no frame processed"


def test_each_step_runs_what_its_label_names(monkeypatch):
    """Every vibration step compiles the localiser and dtype its name gives (the demo's windows too
    when locate's follow it in the plan), and every track step its own geometry."""
    from vibrotrack.pipeline import warmup

    ran = []
    monkeypatch.setattr(warmup, "_vibration_step", lambda loc, dt: ran.append(
        warmup._vibration_label("", loc, dt).split(": ", 1)[1]))
    monkeypatch.setattr(warmup, "_track_step", lambda size, tpl, c, dt: ran.append((size, tpl, c, dt)))
    plan = warmup_plan(["demo", "locate", "track"], locate={"fps": 1000.0, "f0": 80.0})
    for _, run in plan:
        run()
    names = [n for n, _ in plan]
    for name, what in zip(names[:1 + len(LOCATE_DTYPES)], ran):
        assert name.endswith(what), (name, what)
    assert ran[1 + len(LOCATE_DTYPES):] == [((640, 480), (40, 32), c, dt) for c in (1, 3) for dt in TRACK_DTYPES]
