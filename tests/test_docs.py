"""README.md and docs/: their examples run, their links resolve, nothing points outside the repository.

* Every ```python block of README.md runs, in a folder holding the small synthetic inputs it reads
  (``seq/`` as ``vibrotrack synth av-drone --quick --out seq`` lays it out, and ``fan.npy``), unless
  the line before its fence is ``<!-- docs-test: skip (reason) -->``. A ```python block of a docs/ page runs when the
  line before its fence is ``<!-- docs-test: run -->``. The examples run in the cpu pass of the suite only: they
  call the library's API, the same on every arch, and the kernels and pipeline under them are checked on each
  arch by tests/kernels and tests/pipeline (on lavapipe README's tracking examples took ~26 s of a cold run).
* Every ``vibrotrack ...`` line of a ```bash block, and every ``$ vibrotrack ...`` line of a
  ```console block (README.md and docs/), parses with the command line's own parser, so a renamed
  command or option cannot stay in the docs.
* Relative links and images of README.md and docs/*.md point to files of the repository, and the
  sections of docs/method.md that code and docs cite (``method.md §2.1``) exist.
* No tracked text file refers to material outside the repository (the project's private notes).
"""

from __future__ import annotations

import contextlib
import io
import json
import re
import shlex
import subprocess
from pathlib import Path

import numpy as np
import pytest

from conftest import ARCH

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
PAGES = [README, *sorted(DOCS.glob("*.md"))]
MAX_README_LINES = 220

#: README's fusion examples track a 320 x 240 RGB sequence, as the experiments' fusion experiment does
#: (tests/pipeline/experiments): on one worker, the correlation forms of that geometry compile once.
pytestmark = pytest.mark.xdist_group("av-drone-320x240")

#: Strings that refer outside the repository (assembled so that this file does not contain them).
OUTSIDE_REFERENCES = ("../" + "shared", "SPEC" + ".md", "seed" + " 00")

_FENCE = re.compile(r"^```([\w+-]*)[ \t]*\n(.*?)^```[ \t]*$", re.M | re.S)
_MARK = re.compile(r"<!--\s*docs-test:\s*(run|skip)\b[^>]*-->\s*$")
_LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_SECTION_CITE = re.compile(r"method\.md\s*§\s*(\d+(?:\.\d+)?)")


def _blocks(page):
    """``(lang, first line number, body, mark)`` of every fenced block of ``page``."""
    text = page.read_text(encoding="utf-8")
    out = []
    for m in _FENCE.finditer(text):
        before = text[:m.start()].rstrip("\n").rsplit("\n", 1)[-1]
        mark = _MARK.search(before)
        line = text.count("\n", 0, m.start()) + 2
        out.append((m.group(1).lower(), line, m.group(2), mark.group(1) if mark else None))
    return out


def _runnable():
    cases = []
    for page in PAGES:
        for lang, line, body, mark in _blocks(page):
            if lang != "python":
                continue
            run = mark == "run" if page != README else mark != "skip"
            if run:
                cases.append(pytest.param(page, line, body, id=f"{page.relative_to(ROOT)}:{line}"))
    return cases


def _command_lines():
    cases = []
    for page in PAGES:
        for lang, line, body, _ in _blocks(page):
            if lang not in ("bash", "sh", "shell", "console"):
                continue
            joined = body.replace("\\\n", " ")
            for k, raw in enumerate(joined.splitlines()):
                cmd = raw.strip()
                if lang == "console":  # commands after a "$ " prompt; the other lines are their output
                    if not cmd.startswith("$ "):
                        continue
                    cmd = cmd[2:]
                for part in re.split(r"\s*&&\s*", cmd):
                    words = shlex.split(part, comments=True)
                    while words and "=" in words[0] and not words[0].startswith("-"):
                        words = words[1:]  # VAR=value prefixes
                    if words and words[0] == "vibrotrack":
                        cases.append(pytest.param(words[1:], id=f"{page.relative_to(ROOT)}:{line + k}"))
    return cases


@pytest.fixture(scope="module")
def sequence_dir(tmp_path_factory):
    """A folder with the small synthetic inputs README's examples read.

    ``seq/`` is laid out as ``vibrotrack synth av-drone --quick --out seq`` writes it: a textured
    35 x 18 px target moves from (95, 128) across 12 RGB frames of 320 x 240 at 24 fps; 6 acoustic
    maps (30 x 40, 12 fps) hold a Gaussian lobe on it; 8 microphones on a 0.2 m circle carry 6 frames
    of 1024 noise samples at 12288 Hz. ``fan.npy`` (with ``fan.json``) is 0.2 s of 64 x 64 frames at
    2000 fps with a 12 x 12 px patch flickering at 111 Hz.
    """
    from vibrotrack.pipeline.acoustic.imaging import write_geometry
    from vibrotrack.pipeline.io.boxes import write_boxes

    root = tmp_path_factory.mktemp("docs")
    seq = root / "seq"
    seq.mkdir()
    rng = np.random.default_rng(7)
    T, H, W, w, h = 12, 240, 320, 35, 18
    background = rng.integers(60, 120, size=(H, W, 3), dtype=np.uint8)
    target = rng.integers(0, 256, size=(h, w, 3), dtype=np.uint8)
    frames = np.repeat(background[None], T, axis=0)
    boxes = []
    for t in range(T):
        x, y = 95 + 3 * t, 128 - t
        frames[t, y:y + h, x:x + w] = target
        boxes.append((x, y, w, h))
    np.save(seq / "visible.npy", frames)
    write_boxes(seq / "groundtruth.txt", np.array(boxes, dtype=np.float64))
    yy, xx = (np.mgrid[0:30, 0:40] + 0.5) * 8
    lobes = [np.exp(-((xx - (x + w / 2)) ** 2 + (yy - (y + h / 2)) ** 2) / 400.0) for x, y, _, _ in boxes[::2]]
    np.save(seq / "acoustic.npy", np.stack(lobes).astype(np.float32))
    angles = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    write_geometry(seq / "geometry.xml", np.c_[0.2 * np.cos(angles), 0.2 * np.sin(angles), np.zeros(8)])
    np.save(seq / "signals.npy", rng.normal(0.0, 0.1, size=(6 * 1024, 8)).astype(np.float32))

    fps, n = 2000, 400
    on = (np.arange(n) * 111 / fps) % 1.0 < 0.5
    fan = rng.integers(40, 60, size=(n, 64, 64), dtype=np.uint8)
    fan[:, 26:38, 26:38] = np.where(on, 200, 40).astype(np.uint8)[:, None, None]
    np.save(root / "fan.npy", fan)
    (root / "fan.json").write_text(json.dumps({"fps": fps}))
    return root


@pytest.mark.skipif(ARCH != "cpu", reason="the examples run once, in the cpu pass of the suite")
@pytest.mark.parametrize("page, line, body", _runnable())
def test_python_example_runs(page, line, body, sequence_dir, monkeypatch):
    monkeypatch.chdir(sequence_dir)
    code = compile(body, f"{page.relative_to(ROOT)}:{line}", "exec")
    with contextlib.redirect_stdout(io.StringIO()):
        exec(code, {"__name__": "__docs__"})


@pytest.mark.arch_independent
@pytest.mark.parametrize("argv", _command_lines())
def test_command_line_example_parses(argv):
    from vibrotrack.pipeline.cli import build_parser

    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            build_parser().parse_args(argv)
    except SystemExit as e:
        pytest.fail(f"`vibrotrack {shlex.join(argv)}` does not parse (exit {e.code}): {err.getvalue().strip()}")


@pytest.mark.arch_independent
def test_readme_is_a_front_door():
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= MAX_README_LINES, f"README.md has {len(lines)} lines; keep it <= {MAX_README_LINES}"


@pytest.mark.arch_independent
def test_readme_holds_the_command_that_ci_runs():
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    command = next(ln for ln in reversed(ci) if ln.strip() and not ln.lstrip().startswith("#"))
    blocks = [body.strip() for lang, _, body, _ in _blocks(README) if lang == "bash"]
    assert command.strip() in blocks, f"README.md has no bash block that is exactly .ci/run's command {command!r}"


def _links(page):
    text = _FENCE.sub("", page.read_text(encoding="utf-8"))
    text = re.sub(r"`[^`\n]*`", "", text)
    return [t for t in _LINK.findall(text) + re.findall(r"<img[^>]*\bsrc=\"([^\"]+)\"", text)
            if not re.match(r"^[a-z][a-z0-9+.-]*:", t, re.I)]


def _anchors(page):
    """GitHub's anchors of the headings of ``page``: lower case, punctuation dropped, spaces to ``-``."""
    text = _FENCE.sub("", page.read_text(encoding="utf-8"))
    return {re.sub(r"[^\w\- ]", "", h.strip().lower()).replace(" ", "-")
            for h in re.findall(r"^#{1,6}\s+(.+?)\s*#*\s*$", text, re.M)}


@pytest.mark.arch_independent
@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(page):
    broken = []
    for target in _links(page):
        file, _, anchor = target.partition("#")
        path = (page.parent / file).resolve() if file else page
        if not path.exists() or ROOT.resolve() not in (path, *path.parents):
            broken.append(target)
        elif anchor and path.suffix == ".md" and anchor not in _anchors(path):
            broken.append(target)
    assert not broken, f"{page.relative_to(ROOT)} links to files or headings that are not in the repository: {broken}"


def _tracked_files():
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return [ROOT / p for p in out.decode().split("\0") if p and (ROOT / p).is_file()]


def test_method_sections_cited_exist():
    text = (DOCS / "method.md").read_text(encoding="utf-8")
    headings = set(re.findall(r"^#{2,4}\s+(\d+(?:\.\d+)?)\.?\s", text, re.M))
    cited = {}
    for path in _tracked_files():
        if path.suffix in (".py", ".md"):
            for sec in _SECTION_CITE.findall(path.read_text(encoding="utf-8", errors="replace")):
                cited.setdefault(sec, path.relative_to(ROOT))
    assert {"1", "2", "2.1", "2.2", "2.3", "2.4", "2.5", "3"} <= headings
    missing = {sec: str(where) for sec, where in cited.items() if sec not in headings}
    assert not missing, f"docs/method.md has no section for these citations (section: first file): {missing}"


def test_no_file_refers_outside_the_repository():
    found = []
    for path in _tracked_files():
        data = path.read_bytes()
        if b"\0" in data:
            continue  # binary
        text = data.decode("utf-8", errors="replace").lower()
        found += [f"{path.relative_to(ROOT)}: {s!r}" for s in OUTSIDE_REFERENCES if s.lower() in text]
    assert not found, "tracked files refer to material outside the repository:\n" + "\n".join(found)
