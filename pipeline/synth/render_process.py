"""Render a fan scene in a child process, so that the caller can load or compile kernels meanwhile.

:func:`start_fan_scene` starts ``python -m vibrotrack.pipeline.synth.render_process SPEC``: the
child renders :func:`~vibrotrack.pipeline.synth.hfr.render_fan_scene` straight into ``out_npy``
(:func:`~vibrotrack.pipeline.synth.hfr.write_scene`) and prints write_scene's answer, with the
seconds it rendered for, as JSON. It never imports Taichi. ``vibrotrack demo`` uses it: on two cores
the scene renders while the parent's Taichi frontend and compiler run (in a thread the two would take
turns: the frontend is Python and the compiler keeps the GIL). A plain child process rather than
``multiprocessing``: its spawn start re-imports the caller's main script, which fails for a script
without an ``if __name__ == "__main__"`` guard.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import time

__all__ = ["SceneJob", "start_fan_scene"]


class SceneJob:
    """A scene rendering in a child process (:func:`start_fan_scene`); a context manager that
    stops the child if the block is left before :meth:`result`."""

    def __init__(self, proc):
        self._proc = proc

    def result(self):
        """Wait for the child; write_scene's answer plus ``render_s``.

        Raises
        ------
        RuntimeError
            The child failed (its last line of error output is in the message).
        """
        out, err = self._proc.communicate()
        if self._proc.returncode != 0:
            last = next((ln for ln in reversed(err.splitlines()) if ln.strip()), f"exit status {self._proc.returncode}")
            raise RuntimeError(f"rendering the scene failed: {last.strip()}")
        return json.loads(out)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self._proc.poll() is None:
            self._proc.kill()
            self._proc.communicate()


def start_fan_scene(out_npy, fans, **kwargs):
    """Start rendering a fan scene into ``out_npy`` in a child process.

    Parameters
    ----------
    out_npy : path ending in ``.npy``
    fans : list of Fan
        Their fields must be JSON values (a motion ``path`` of ``None`` or a dict).
    **kwargs
        :func:`~vibrotrack.pipeline.synth.hfr.render_fan_scene`'s other keyword arguments (JSON values).

    Returns
    -------
    SceneJob
    """
    spec = {"out_npy": os.fspath(out_npy), "fans": [dataclasses.asdict(f) for f in fans], **kwargs}
    proc = subprocess.Popen([sys.executable, "-m", __name__, json.dumps(spec)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    return SceneJob(proc)


def _main(argv):
    from vibrotrack.pipeline.synth.hfr import Fan, render_fan_scene, write_scene

    spec = json.loads(argv[0])
    fans = [Fan(**f) for f in spec.pop("fans")]
    t0 = time.perf_counter()
    scene = write_scene(spec.pop("out_npy"), render_fan_scene, fans=fans, **spec)
    scene["render_s"] = time.perf_counter() - t0
    json.dump(scene, sys.stdout)


if __name__ == "__main__":
    _main(sys.argv[1:])
