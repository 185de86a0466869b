"""Backend selection: one Taichi arch per process, chosen once, never a silent fallback.

Taichi is initialised by :func:`init`, or lazily by the first kernel call (through
:func:`ensure_init`) from the ``VIBROTRACK_ARCH`` environment variable (default ``cpu``).
Importing :mod:`vibrotrack.kernels` never initialises Taichi.

Three facts of Taichi 1.7.4 shape this module:

* a second ``ti.init`` in one process can segfault, so :func:`init` refuses to switch arch;
* kernels must run in the thread that called ``ti.init`` (Taichi's LLVM context asserts
  otherwise), so :func:`ensure_init` checks the calling thread and raises a readable error;
* its offline cache of compiled kernels can hand back the binary of an *earlier version* of a
  kernel whose source changed (a kernel factory's changed image layout then runs the old code
  and segfaults), so :func:`init` keeps the cache in a directory named after a hash of this
  package's kernel sources (:func:`kernel_cache_path`).
"""

from __future__ import annotations

import contextlib
import functools
import glob
import hashlib
import json
import os
import shutil
import subprocess
import sys
import threading

__all__ = [
    "ARCHS",
    "BackendError",
    "auto_reason",
    "init",
    "ensure_init",
    "is_initialized",
    "current_arch",
    "probe_archs",
    "vulkan_is_software",
    "cpu_vector_bits",
]

#: Taichi 1.7.4 cuts a CPU range-for whose bound is a runtime value into tasks of this many
#: iterations (its adaptive block size, ``codegen_cpu.cpp``), one task per thread at a time, so a
#: loop of fewer iterations runs on one thread (measured: 512 iterations of equal work used 1.00
#: cores, 1024 used 1.99).
CPU_TASK = 512
#: CPU kernels whose outer loop has fewer work items run ``items * spread >= CPU_SPREAD``
#: iterations instead, of which every ``spread``-th does an item and the rest nothing
#: (:mod:`._parallel`).
CPU_SPREAD = 2 * CPU_TASK

#: Arch names accepted by :func:`init` (``gpu`` = any GPU arch; ``auto`` = best available).
ARCHS = ("cpu", "cuda", "vulkan", "metal", "gpu", "auto")
_GPU_ARCHS = ("cuda", "metal", "vulkan")
_SOFTWARE_VULKAN_ICDS = ("lvp_icd", "lavapipe", "swiftshader")


class BackendError(RuntimeError):
    """The requested Taichi backend cannot be used here (unavailable, or already chosen)."""


_state = {"arch": None, "thread": None, "auto_reason": None}
_lock = threading.Lock()


def _ti():
    import taichi as ti

    return ti


#: Bound of :func:`memoize_frontend_positions`'s table (entries; each a few hundred bytes).
_POSITIONS_MAX = 200_000


def memoize_frontend_positions():
    """Make Taichi's frontend format each source position once instead of once per visit.

    Taichi 1.7.4's AST transformer formats the source position of every statement and expression
    it visits (file, line and a caret line, wrapped with ``textwrap``) to attach to the IR for its
    error messages. A ``ti.func`` is transformed again at every call site and inside every
    ``ti.static`` unrolled iteration, so the same few thousand nodes are formatted hundreds of
    thousands of times: in the one-launch correlation kernel 60 % of the frontend's time, which
    every process pays again (the frontend runs before Taichi looks in its offline cache). This
    wraps ``ASTTransformerContext.get_pos_info`` in a table keyed by everything the text depends on
    (file, offsets, function name, node type and span, the spanned source lines): the same strings,
    so the same IR, error messages and offline-cache keys. Called by :func:`init`; idempotent.
    """
    from taichi.lang.ast import ast_transformer_utils

    ctx_type = ast_transformer_utils.ASTTransformerContext
    original = ctx_type.get_pos_info
    if getattr(original, "memoized_by_vibrotrack", False):
        return
    table = {}

    @functools.wraps(original)
    def get_pos_info(self, node):
        key = (self.file, self.lineno_offset, self.indent, self.func.func.__name__, type(node), node.lineno,
               node.end_lineno, node.col_offset, node.end_col_offset, tuple(self.src[node.lineno - 1:node.end_lineno]))
        info = table.get(key)
        if info is None:
            if len(table) >= _POSITIONS_MAX:
                table.clear()
            info = table[key] = original(self, node)
        return info

    get_pos_info.memoized_by_vibrotrack = True
    ctx_type.get_pos_info = get_pos_info


def _ti_arch(name):
    ti = _ti()
    return {"cpu": ti.cpu, "cuda": ti.cuda, "vulkan": ti.vulkan, "metal": ti.metal, "gpu": ti.gpu}[name]


def _arch_name(ti_arch):
    """Taichi's arch enum as our name (the CPU arch is called x64 or arm64 inside Taichi)."""
    name = ti_arch.name
    return "cpu" if name in ("x64", "arm64") else name


def _compiled_with(name):
    """Whether this Taichi build contains arch ``name`` (says nothing about a device being present)."""
    if name == "cpu":
        return True
    from taichi._lib import core

    fn = {"cuda": core.with_cuda, "vulkan": core.with_vulkan, "metal": core.with_metal}[name]
    try:
        return bool(fn())
    except Exception:
        return False


def vulkan_is_software():
    """True when the only Vulkan device here can be a software one (Mesa lavapipe, SwiftShader).

    Such a device runs our kernels on the CPU through an extra layer, so ``auto`` prefers ``cpu``.
    On Linux a hardware Vulkan device needs a DRM render node or an NVIDIA device file; without
    either, or when every installed driver is a software one, the answer is True.
    """
    icds = []
    for d in ("/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d", "/usr/local/share/vulkan/icd.d"):
        icds += glob.glob(os.path.join(d, "*.json"))
    env = os.environ.get("VK_ICD_FILENAMES") or os.environ.get("VK_DRIVER_FILES")
    if env:
        icds = env.split(os.pathsep)
    if icds and all(any(s in os.path.basename(p).lower() for s in _SOFTWARE_VULKAN_ICDS) for p in icds):
        return True
    if sys.platform.startswith("linux"):
        return not (glob.glob("/dev/dri/renderD*") or glob.glob("/dev/nvidia[0-9]*"))
    return False


_PROBE = r"""
import json, sys
import taichi as ti
name = sys.argv[1]
ti.init(arch=getattr(ti, name), log_level=ti.ERROR)
got = ti.lang.impl.current_cfg().arch.name
got = "cpu" if got in ("x64", "arm64") else got
print(json.dumps({"arch": got}))
"""


def probe_archs(names=("cpu", "cuda", "vulkan", "metal"), timeout=120):
    """Try ``ti.init`` for each arch in its own subprocess.

    Returns
    -------
    dict
        ``{name: True | False}``: whether Taichi really starts on that arch here (a silent fallback
        to CPU counts as False). Each probe runs in a fresh process because Taichi cannot be
        re-initialised safely in one.
    """
    return {name: probe_arch(name, timeout)[0] for name in names}


def probe_arch(name, timeout=120):
    """One probe of :func:`probe_archs`: ``(started, reason)``, where ``reason`` is ``""`` when Taichi
    started on ``name``, else the last line the probe wrote to stderr, or why it did not run
    (a silent fallback to CPU says so)."""
    try:
        res = subprocess.run(
            [sys.executable, "-c", _PROBE, name],
            capture_output=True,
            text=True,
            timeout=timeout,
            env={**os.environ, "TI_LOG_LEVEL": "error"},
        )
    except (subprocess.TimeoutExpired, OSError) as exc:
        return False, str(exc)
    line = [ln for ln in res.stdout.splitlines() if ln.startswith("{")]
    try:
        got = json.loads(line[-1])["arch"] if res.returncode == 0 and line else None
    except (ValueError, KeyError):
        got = None
    if got == name:
        return True, ""
    if got is not None:
        return False, f"Taichi fell back to {got}"
    errors = [ln.strip() for ln in res.stderr.splitlines() if ln.strip()]
    return False, errors[-1][:300] if errors else f"the probe exited with status {res.returncode}"


def _pick_auto():
    order = ["cuda", "metal"] + ([] if vulkan_is_software() else ["vulkan"])
    avail = probe_archs(order)
    for name in order:
        if avail.get(name):
            return name, f"auto: picked {name} (first available of {', '.join(order)})"
    why = "no CUDA, Metal or hardware Vulkan device initialises"
    if vulkan_is_software():
        why += "; the Vulkan driver here is a software one, slower than the CPU backend"
    return "cpu", f"auto: picked cpu ({why})"


def kernel_cache_path(base=None, sources=None):
    """Taichi's offline-cache directory for this version of the kernels.

    ``base`` (default ``TI_OFFLINE_CACHE_FILE_PATH`` or ``~/.cache/taichi/ticache``) joined with
    ``vibrotrack-<hash>``, the hash taken over ``sources`` (default: the bytes of every module of
    :mod:`vibrotrack.kernels` and its subpackages), so that changed kernels never meet binaries
    compiled from their old source. The four most recently used such directories are kept; older ones are removed.
    """
    if base is None:
        base = os.environ.get("TI_OFFLINE_CACHE_FILE_PATH") or os.path.join(
            os.path.expanduser("~"), ".cache", "taichi", "ticache")
    if sources is None:
        here = os.path.dirname(os.path.abspath(__file__))
        sources = []
        for path in sorted(glob.glob(os.path.join(here, "**", "*.py"), recursive=True)):
            with open(path, "rb") as f:
                sources.append(f.read())
    digest = hashlib.sha256()
    for src in sources:
        digest.update(hashlib.sha256(src).digest())
    path = os.path.join(base, "vibrotrack-" + digest.hexdigest()[:16])
    try:
        old = sorted(glob.glob(os.path.join(base, "vibrotrack-*")), key=os.path.getmtime, reverse=True)
        for stale in [d for d in old if d != path][3:]:
            shutil.rmtree(stale, ignore_errors=True)
        os.makedirs(path, exist_ok=True)
        os.utime(path)
    except OSError:
        pass  # a read-only or missing home: Taichi reports its own cache problems
    return path


def init(arch=None, **ti_kwargs):
    """Choose the Taichi backend for this process.

    Parameters
    ----------
    arch : {"cpu", "cuda", "vulkan", "metal", "gpu", "auto"}, optional
        Backend. ``None`` reads ``VIBROTRACK_ARCH`` (default ``"cpu"``). ``"gpu"`` takes any GPU
        arch Taichi finds; ``"auto"`` picks the best available and reports which (see
        :func:`current_arch`). Unlike plain Taichi, an arch that does not start here is an error,
        never a silent fallback to CPU.
    **ti_kwargs
        Passed to ``ti.init`` (for example ``debug=True`` or ``cpu_max_num_threads=2``). Unless
        ``offline_cache_file_path`` is among them, compiled kernels are cached in
        :func:`kernel_cache_path`.

    Returns
    -------
    str
        The arch in use.

    Raises
    ------
    ValueError
        ``arch`` is not one of :data:`ARCHS`.
    BackendError
        The arch does not initialise on this machine, or another arch was chosen earlier in this
        process (Taichi cannot switch arch safely: run one process per arch).
    """
    if arch is None:
        arch = os.environ.get("VIBROTRACK_ARCH", "").strip() or "cpu"
    arch = str(arch).strip().lower()
    if arch not in ARCHS:
        raise ValueError(f"arch must be one of {', '.join(ARCHS)}; got {arch!r}")
    with _lock:
        if _state["arch"] is not None:
            if arch in (_state["arch"], "auto") or (arch == "gpu" and _state["arch"] in _GPU_ARCHS):
                return _state["arch"]
            raise BackendError(
                f"vibrotrack is already running on {_state['arch']!r} in this process; "
                f"Taichi cannot switch to {arch!r} safely. Start a new process with "
                f"VIBROTRACK_ARCH={arch} (or --arch {arch})."
            )
        reason = None
        if arch == "auto":
            arch, reason = _pick_auto()
        if arch != "gpu" and not _compiled_with(arch):
            raise BackendError(
                f"arch {arch!r} is not available on this machine (no driver or device for it); "
                "`vibrotrack info` lists the archs that initialise here")
        ti = _ti()
        memoize_frontend_positions()
        kwargs = {"default_fp": ti.f32, "default_ip": ti.i32, "log_level": ti.WARN}
        env_cache = None
        if ti_kwargs.get("offline_cache", True) and "offline_cache_file_path" not in ti_kwargs:
            kwargs["offline_cache_file_path"] = kernel_cache_path()
            # the path is under TI_OFFLINE_CACHE_FILE_PATH where that is set: hidden from ti.init,
            # which would otherwise warn that its argument overrides the variable
            env_cache = os.environ.pop("TI_OFFLINE_CACHE_FILE_PATH", None)
        kwargs.update(ti_kwargs)
        try:
            ti.init(arch=_ti_arch(arch), **kwargs)
        finally:
            if env_cache is not None:
                os.environ["TI_OFFLINE_CACHE_FILE_PATH"] = env_cache
        got = _arch_name(ti.lang.impl.current_cfg().arch)
        if (arch == "gpu" and got not in _GPU_ARCHS) or (arch != "gpu" and got != arch):
            _state["arch"] = got  # Taichi is now running on `got`; it cannot be re-initialised
            _state["thread"] = threading.get_ident()
            raise BackendError(
                f"arch {arch!r} is not available on this machine (Taichi fell back to {got!r}); "
                "`vibrotrack info` lists the archs that initialise here"
            )
        _state.update(arch=got, thread=threading.get_ident(), auto_reason=reason)
        return got


def is_initialized():
    """Whether :func:`init` has run in this process."""
    return _state["arch"] is not None


def current_arch():
    """The arch in use, or ``None`` before initialisation."""
    return _state["arch"]


def auto_reason():
    """Why ``auto`` picked the arch in use (``None`` if ``auto`` was not used)."""
    return _state["auto_reason"]


def ensure_init():
    """Initialise lazily (from ``VIBROTRACK_ARCH``) and check that this is Taichi's thread.

    Every public kernel wrapper calls this before launching a kernel.

    Raises
    ------
    BackendError
        Called from another thread than the one that initialised Taichi.
    """
    if _state["arch"] is None:
        init()
    if threading.get_ident() != _state["thread"]:
        raise BackendError(
            "vibrotrack kernels must run in the thread that initialised Taichi "
            f"(thread {_state['thread']}), but were called from thread {threading.get_ident()}. "
            "Use one task thread per process (for Dask: threads_per_worker=1) and call "
            "vibrotrack.kernels.init() inside it."
        )
    return _state["arch"]


@contextlib.contextmanager
def compile_options(**options):
    """Taichi compile options for the kernels that compile inside the block, restored after it.

    Taichi reads its compile configuration when a kernel is first launched (and compiled), not
    when it is defined, and it has one configuration per process; this sets fields of it for one
    launch. Used where one kernel compiles much faster with a pass off and runs as fast (see
    :func:`vibrotrack.kernels._vibration.feature._feature_kernel`). A launch of an already compiled
    kernel is unaffected.

    Parameters
    ----------
    **options
        Fields of Taichi's ``CompileConfig`` (for example ``cfg_optimization=False``).
    """
    cfg = _ti().lang.impl.current_cfg()
    before = {name: getattr(cfg, name) for name in options}
    try:
        for name, value in options.items():
            setattr(cfg, name, value)
        yield
    finally:
        for name, value in before.items():
            setattr(cfg, name, value)


def read_cpuinfo(path="/proc/cpuinfo"):
    """The first processor's block of ``/proc/cpuinfo`` as ``{field: value}`` (empty if unreadable)."""
    fields = {}
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            for line in f:
                if not line.strip():
                    if fields:
                        break
                    continue
                key, _, value = line.partition(":")
                fields.setdefault(key.strip().lower(), value.strip())
    except OSError:
        pass
    return fields


def vector_bits_from_cpuinfo(path="/proc/cpuinfo"):
    """512 where the ``flags`` of ``path`` (:func:`read_cpuinfo`) list ``avx512f``, else 256 (also where it is unreadable)."""
    return 512 if "avx512f" in read_cpuinfo(path).get("flags", "").split() else 256


@functools.cache
def cpu_vector_bits():
    """Width in bits of this CPU's widest vector registers that LLVM may use: 512 where
    ``/proc/cpuinfo`` lists ``avx512f``, else 256 (AVX2 hosts, and any host without that file).

    Taichi compiles for the host CPU, so this decides how many pixels a CPU kernel gives each
    thread (a layout and speed choice; results do not depend on it). Read once per process.
    """
    return vector_bits_from_cpuinfo()


def sync():
    """Wait for all launched kernels to finish (for timing; a no-op on CPU)."""
    if _state["arch"] is not None:
        _ti().sync()
