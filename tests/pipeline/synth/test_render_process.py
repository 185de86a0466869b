"""The fan scene rendered in a child process (vibrotrack.pipeline.synth.render_process), as
`vibrotrack demo` does while it compiles: the same files as rendering in this process, a child's
failure as a one-line error, and no child left running when the caller gives up."""

import json
import time

import numpy as np
import pytest

from vibrotrack.pipeline.synth.hfr import fan_scene_defaults, render_fan_scene, write_scene
from vibrotrack.pipeline.synth.render_process import start_fan_scene

SCENE = {"size": [40, 48], "fps": 2000.0, "duration": 0.01, "background": "wallpaper", "background_level": 60.0,
         "seed": 3}


def _fans():
    fans = fan_scene_defaults((40, 48))
    fans[0].path = {"kind": "sine", "amplitude": (5.0, 0.0), "period_s": 1.0}
    return fans


def test_child_writes_what_this_process_would(tmp_path):
    with start_fan_scene(tmp_path / "child.npy", _fans(), **SCENE) as job:
        got = job.result()
    want = write_scene(tmp_path / "here.npy", render_fan_scene, fans=_fans(), **SCENE)
    assert got["render_s"] > 0 and got["n_frames"] == want["n_frames"] == 20 and got["size"] == [40, 48]
    np.testing.assert_array_equal(np.load(got["frames"]), np.load(want["frames"]))
    assert open(got["truth"]).read() == open(want["truth"]).read()
    assert json.load(open(got["params"])) == json.load(open(want["params"]))


def test_child_failure_is_a_one_line_error(tmp_path):
    with start_fan_scene(tmp_path / "bad.npy", _fans(), **{**SCENE, "size": [4, 4]}) as job:
        with pytest.raises(RuntimeError, match=r"^rendering the scene failed: ValueError: size must be at least 8x8") as err:
            job.result()
    assert "\n" not in str(err.value)
    assert not (tmp_path / "bad.npy").exists()


def test_leaving_early_stops_the_child(tmp_path):
    with start_fan_scene(tmp_path / "long.npy", _fans(), **{**SCENE, "size": [256, 256], "duration": 5.0}) as job:
        time.sleep(0.2)
    assert job._proc.poll() is not None
