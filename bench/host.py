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

#: /proc/cpuinfo flags that decide which vector code LLVM may generate
ISA_FLAGS = ("sse4_2", "avx", "avx2", "fma", "avx512f", "avx512bw", "avx512vl", "avx512_vnni", "neon", "asimd", "sve")
CPUINFO = "/proc/cpuinfo"
CACHE_DIR = "/sys/devices/system/cpu/cpu0/cache"


def _version(pkg):
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(pkg)
    except PackageNotFoundError:
        return None


def read_cpuinfo(path=CPUINFO):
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


def measure_bandwidth(megabytes=64, repeats=5):
    """Memory copy bandwidth in GB/s (bytes read plus bytes written), best of ``repeats`` NumPy copies.

    One thread, arrays well beyond the last-level cache: the stream rate one core sustains, the
    bound of a per-pixel streaming kernel that runs on one core.
    """
    import numpy as np

    n = megabytes * (1 << 20) // 8
    src = np.ones(n)
    dst = np.empty_like(src)
    np.copyto(dst, src)  # first touch of the pages
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        np.copyto(dst, src)
        best = min(best, time.perf_counter() - t0)
    return round(2 * src.nbytes / best / 1e9, 2)


def host_fingerprint(bandwidth=False):
    """What identifies this host's CPU and the code generator, for every result document.

    Parameters
    ----------
    bandwidth : bool
        Measure the memory copy bandwidth (:func:`measure_bandwidth`, ~0.3 s) too.

    Returns
    -------
    dict
        ``cpu_model``, ``vendor``, ``cpu_family``, ``model``, ``stepping``, ``cores`` (logical CPUs),
        ``isa`` (those of :data:`ISA_FLAGS` the CPU has), ``caches`` (:func:`read_caches`),
        ``mhz``, ``taichi``, ``llvm``, ``memory_bandwidth_gbs`` (None unless measured) and
        ``load_average`` (1-minute, when the fingerprint was taken).
    """
    info = read_cpuinfo()
    flags = set(info.get("flags", info.get("features", "")).split())
    try:
        load = round(os.getloadavg()[0], 2)
    except (OSError, AttributeError):
        load = None
    return {
        "cpu_model": info.get("model name") or platform.processor() or platform.machine() or None,
        "vendor": info.get("vendor_id"),
        "cpu_family": info.get("cpu family"),
        "model": info.get("model"),
        "stepping": info.get("stepping"),
        "cores": os.cpu_count(),
        "isa": [f for f in ISA_FLAGS if f in flags],
        "caches": read_caches(),
        "mhz": info.get("cpu mhz"),
        "taichi": _version("taichi"),
        "llvm": _taichi_llvm(),
        "memory_bandwidth_gbs": measure_bandwidth() if bandwidth else None,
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
