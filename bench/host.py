"""The host fingerprint recorded with every benchmark document.

Figures from two machines are never compared in one ratio: the report groups documents by
:func:`host_key`, which is made of what decides a kernel's speed on a CPU (model, family/model,
logical cores, the vector ISA extensions, cache sizes) and of the Taichi/LLVM versions that
generated the code.
"""

from __future__ import annotations

import os
import platform
import subprocess
import time
from pathlib import Path

from vibrotrack.kernels._backend import read_cpuinfo  # the kernels' layout reads the same flags

#: /proc/cpuinfo flags that decide which vector code LLVM may generate
ISA_FLAGS = ("sse4_2", "avx", "avx2", "fma", "avx512f", "avx512bw", "avx512vl", "avx512_vnni", "neon", "asimd", "sve")
CACHE_DIR = "/sys/devices/system/cpu/cpu0/cache"


def _version(pkg):
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(pkg)
    except PackageNotFoundError:
        return None


def read_caches(cache_dir=CACHE_DIR):
    """``{"L1d": "48K", "L1i": "32K", "L2": "2048K", "L3": "..."}`` of cpu0, from sysfs (empty if unreadable)."""
    out = {}
    root = Path(cache_dir)
    try:
        entries = sorted(root.glob("index*"))
    except OSError:
        return out
    for d in entries:
        try:
            level = (d / "level").read_text().strip()
            kind = (d / "type").read_text().strip()
            size = (d / "size").read_text().strip()
        except OSError:
            continue
        suffix = {"Data": "d", "Instruction": "i"}.get(kind, "")
        out[f"L{level}{suffix}"] = size
    return out


def _taichi_llvm():
    """LLVM version Taichi's CPU and CUDA backends were built with (imports taichi; None without it)."""
    try:
        from taichi._lib import core
    except Exception:  # taichi missing or broken: the document says so by a None
        return None
    try:
        return str(core.get_llvm_target_support())
    except Exception:
        return None


def measure_bandwidth(megabytes=64, repeats=5, threads=1):
    """Memory copy bandwidth in GB/s (bytes read plus bytes written), best of ``repeats`` NumPy copies.

    Arrays well beyond the last-level cache. ``threads=1``: the stream rate one core sustains, the
    bound of a streaming kernel that runs on one core. ``threads > 1``: each of ``threads`` Python
    threads copies its own slice at the same time (NumPy releases the GIL while copying), the bound of
    a streaming kernel that runs on that many cores.
    """
    from concurrent.futures import ThreadPoolExecutor
    from itertools import pairwise

    import numpy as np

    n = megabytes * (1 << 20) // 8
    src = np.ones(n)
    dst = np.empty_like(src)
    np.copyto(dst, src)  # first touch of the pages
    cuts = np.linspace(0, n, threads + 1).astype(int)
    parts = [(dst[a:b], src[a:b]) for a, b in pairwise(cuts)]
    best = float("inf")
    with ThreadPoolExecutor(max_workers=threads) as pool:
        for _ in range(repeats):
            t0 = time.perf_counter()
            list(pool.map(lambda p: np.copyto(*p), parts))
            best = min(best, time.perf_counter() - t0)
    return round(2 * src.nbytes / best / 1e9, 2)


#: Peak-throughput probe: every CPU thread runs ``CHAINS`` independent ``a = a * m + c`` chains on
#: ``LANES``-float32 vectors (``m``, ``c`` runtime scalars, so nothing folds), which LLVM turns into
#: fused multiply-adds, as many independent ones as it takes to hide their latency. Two floating-point
#: operations per lane per step.
PEAK_CHAINS, PEAK_LANES, PEAK_TASKS = 8, 16, 1024


def vector_peak_here():
    """GFLOP/s of the :data:`PEAK_CHAINS` multiply-add probe in this process (initialises Taichi on
    the CPU: call it in a process of its own, as :func:`measure_vector_peak` does)."""
    import numpy as np
    import taichi as ti

    ti.init(arch=ti.cpu, log_level=ti.ERROR)
    C, L, tasks = PEAK_CHAINS, PEAK_LANES, PEAK_TASKS

    def probe(steps, m, c, out):
        for task in range(tasks):
            a = ti.Matrix([[1.0 + 1e-3 * (i * L + lane) for lane in range(L)] for i in range(C)], ti.f32) + task
            for _ in range(steps):
                a = a * m + c
            out[task] = a.sum()

    # this module's annotations are strings (from __future__ import annotations); Taichi wants types
    probe.__annotations__ = {"steps": ti.i32, "m": ti.f32, "c": ti.f32,
                             "out": ti.types.ndarray(dtype=ti.f32, ndim=1)}
    fma = ti.kernel(probe)

    out = np.zeros(tasks, np.float32)
    steps = 64
    fma(steps, 0.999, 1e-4, out)  # compilation
    while True:  # steps for >= 0.2 s a call
        t0 = time.perf_counter()
        fma(steps, 0.999, 1e-4, out)
        if time.perf_counter() - t0 > 0.2:
            break
        steps *= 4
    best = float("inf")
    for _ in range(4):
        t0 = time.perf_counter()
        fma(steps, 0.999, 1e-4, out)
        best = min(best, time.perf_counter() - t0)
    return 2.0 * C * L * tasks * steps / best / 1e9


def measure_vector_peak(timeout=180):
    """Float32 GFLOP/s that Taichi's CPU code reaches on this host with every thread: a register-only
    multiply-add loop (:data:`PEAK_CHAINS` chains of :data:`PEAK_LANES` lanes per thread), measured
    in a subprocess (Taichi is initialised once per process). None if it cannot run.

    This is the compute roof of the roofline: what code from the kernels' compiler, vector width and
    thread pool achieves on pure multiply-adds (operations other than multiply-adds count one each,
    so no real kernel reaches it).
    """
    import sys

    code = "from vibrotrack.bench.host import vector_peak_here; print(vector_peak_here())"
    try:
        res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout)
        return round(float(res.stdout.strip().splitlines()[-1]), 1) if res.returncode == 0 else None
    except (OSError, subprocess.SubprocessError, ValueError, IndexError):
        return None


def nominal_peak(isa, cores, mhz, vendor=None, family=None, model=None):
    """Float32 GFLOP/s from the data sheet arithmetic: cores x GHz x lanes x 2 (a fused multiply-add)
    x 2 (two FMA ports, as on Intel Haswell..Sapphire Rapids server cores and AMD Zen), lanes 16
    with AVX-512, 8 with AVX2/FMA, 4 otherwise, and 4 on AMD Zen 1 and Zen+ (family 23, models
    below 0x30), whose 128-bit units run a 256-bit operation as two halves; None without the clock.
    The clock is the one /proc/cpuinfo reports (base or current, not turbo), so this is a rough
    figure."""
    if not mhz or not cores:
        return None
    lanes = 16 if "avx512f" in isa else 8 if "fma" in isa else 4
    try:
        zen1 = vendor == "AuthenticAMD" and int(family) == 23 and int(model) < 0x30
    except (TypeError, ValueError):
        zen1 = False
    if zen1:
        lanes = min(lanes, 4)
    return round(cores * float(mhz) / 1e3 * lanes * 2 * 2, 1)


def host_fingerprint(bandwidth=False, peak=None):
    """What identifies this host's CPU and the code generator, for every result document.

    Parameters
    ----------
    bandwidth : bool
        Measure the roofline's limits too: copy bandwidth with one thread and with one thread per
        core (:func:`measure_bandwidth`, ~0.5 s), and the vector peak (:func:`measure_vector_peak`,
        ~5 s in a subprocess on a 2-core AMD EPYC family 23).
    peak : bool, optional
        Whether to measure the vector peak with the bandwidth (default: ``bandwidth``); a quick run
        of the harness leaves it out.

    Returns
    -------
    dict
        ``cpu_model``, ``vendor``, ``cpu_family``, ``model``, ``stepping``, ``cores`` (logical CPUs),
        ``isa`` (those of :data:`ISA_FLAGS` the CPU has), ``caches`` (:func:`read_caches`),
        ``mhz``, ``taichi``, ``llvm``, ``memory_bandwidth_gbs`` (one thread),
        ``memory_bandwidth_all_cores_gbs``, ``vector_peak_gflops`` (measured), ``nominal_peak_gflops``
        (:func:`nominal_peak`; the measured ones None unless measured) and ``load_average`` (1-minute,
        when the fingerprint was taken).
    """
    info = read_cpuinfo()
    flags = set(info.get("flags", info.get("features", "")).split())
    try:
        load = round(os.getloadavg()[0], 2)
    except (OSError, AttributeError):
        load = None
    isa = [f for f in ISA_FLAGS if f in flags]
    cores = os.cpu_count()
    return {
        "cpu_model": info.get("model name") or platform.processor() or platform.machine() or None,
        "vendor": info.get("vendor_id"),
        "cpu_family": info.get("cpu family"),
        "model": info.get("model"),
        "stepping": info.get("stepping"),
        "cores": cores,
        "isa": isa,
        "caches": read_caches(),
        "mhz": info.get("cpu mhz"),
        "taichi": _version("taichi"),
        "llvm": _taichi_llvm(),
        "memory_bandwidth_gbs": measure_bandwidth() if bandwidth else None,
        "memory_bandwidth_all_cores_gbs": measure_bandwidth(threads=cores or 1) if bandwidth else None,
        "vector_peak_gflops": measure_vector_peak() if (bandwidth if peak is None else peak) else None,
        "nominal_peak_gflops": nominal_peak(isa, cores, info.get("cpu mhz"), info.get("vendor_id"),
                                            info.get("cpu family"), info.get("model")),
        "load_average": load,
    }


def host_key(host):
    """The identity two documents must share for their figures to be set side by side."""
    if not host:
        return ("unrecorded",)
    return (host.get("cpu_model"), host.get("cpu_family"), host.get("model"), host.get("cores"),
            tuple(host.get("isa") or ()), tuple(sorted((host.get("caches") or {}).items())),
            host.get("taichi"), host.get("llvm"))


def machine_identity(machine):
    """What tells apart the machines (and devices) of two suite documents of one backend.

    Documents written before the fingerprint was recorded are told apart by platform and CPU name.
    """
    fp = machine.get("host")
    who = host_key(fp) if fp else (machine.get("platform"), machine.get("cpu"))
    return who + (machine.get("device"),)


def host_label(host):
    """One line naming the host: ``Intel(R) Xeon(R) ... (family 6 model 85), 2 cores, avx2 avx512f, L2 2048K``."""
    if not host:
        return "host not recorded"
    fam = f" (family {host.get('cpu_family')} model {host.get('model')})" if host.get("cpu_family") else ""
    caches = ", ".join(f"{k} {v}" for k, v in (host.get("caches") or {}).items())
    isa = " ".join(host.get("isa") or ()) or "no AVX"
    return (f"{host.get('cpu_model')}{fam}, {host.get('cores')} logical cores, {isa}"
            + (f", {caches}" if caches else "") + f"; Taichi {host.get('taichi')}, LLVM {host.get('llvm')}")


def _git(args):
    """Output of ``git ARGS`` in the source checkout (None in an installed package, or without git)."""
    from vibrotrack.bench import source_checkout

    root = source_checkout()
    if root is None:
        return None
    try:
        res = subprocess.run(["git", *args], capture_output=True, text=True, cwd=root, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return res.stdout.strip() if res.returncode == 0 else None


def machine_info(host=None):
    """Machine, library versions, the Taichi arch in use, the git commit and the host fingerprint.

    ``host`` is a fingerprint taken earlier (the harness measures one per run); by default one is
    taken here, without the bandwidth measurement. ``git_commit`` is None outside a git checkout
    (an installed package).
    """
    try:
        from vibrotrack import kernels

        arch = kernels.current_arch()
    except Exception:  # not initialised, or kernels missing: said as None
        arch = None
    host = host or host_fingerprint()
    commit = _git(["rev-parse", "--short", "HEAD"]) or None
    dirty = None
    if commit:
        status = _git(["status", "--porcelain", "--untracked-files=no"])
        dirty = None if status is None else bool(status)
    return {
        "platform": platform.platform(),
        "cpu": host.get("cpu_model"),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "arch": arch,
        "device": device_name(arch, host),
        "taichi": _version("taichi"),
        "numpy": _version("numpy"),
        "scipy": _version("scipy"),
        "opencv": _version("opencv-python-headless") or _version("opencv-python"),
        "acoular": _version("acoular"),
        "git_commit": commit,
        "git_dirty": dirty,
        "host": host,
    }


def device_name(arch, host=None):
    """A human name for the device behind ``arch`` (best effort)."""
    if arch in (None, "cpu"):
        return (host or {}).get("cpu_model") or read_cpuinfo().get("model name") or platform.processor() or "cpu"
    if arch == "cuda":
        try:
            out = subprocess.run(["nvidia-smi", "--query-gpu=name", "--format=csv,noheader"],
                                 capture_output=True, text=True, timeout=10).stdout.strip()
            return out.splitlines()[0] if out else "cuda device"
        except (OSError, subprocess.SubprocessError):
            return "cuda device"
    if arch == "vulkan":
        from vibrotrack.kernels import vulkan_is_software

        return "software Vulkan (Mesa lavapipe)" if vulkan_is_software() else "Vulkan device"
    return f"{arch} device"
