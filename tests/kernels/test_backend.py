import os
import subprocess
import sys

import pytest

from vibrotrack import kernels


def test_arch_in_use_is_the_requested_one(taichi_arch):
    assert kernels.current_arch() == taichi_arch
    assert taichi_arch == os.environ.get("VIBROTRACK_ARCH", "cpu")


def test_cannot_switch_arch_in_one_process(taichi_arch):
    other = "vulkan" if taichi_arch == "cpu" else "cpu"
    with pytest.raises(kernels.BackendError, match="cannot switch"):
        kernels.init(other)
    assert kernels.init(taichi_arch) == taichi_arch  # asking again for the same arch is fine


def test_unknown_arch_is_a_clear_error():
    with pytest.raises(ValueError, match="arch must be one of"):
        kernels.init("opengl-please")


def test_import_does_not_initialise_taichi():
    code = "import vibrotrack.kernels as k, vibrotrack.pipeline, sys; print(k.is_initialized(), 'taichi' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]


def test_missing_arch_is_an_error_not_a_fallback():
    avail = kernels.probe_archs(("cuda",))
    if avail["cuda"]:
        pytest.skip("this machine has CUDA")
    # one probe says why: Taichi falls back to the CPU where CUDA does not start
    from vibrotrack.kernels._backend import probe_arch

    assert probe_arch("cuda") == (False, "Taichi fell back to cpu")
    code = "import vibrotrack.kernels as k\ntry:\n k.init('cuda')\nexcept k.BackendError as e: print('ERR', e)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout
    assert "ERR arch 'cuda' is not available" in out


def test_kernel_from_another_thread_is_a_clear_error(taichi_arch):
    import threading

    errors = []

    def work():
        try:
            kernels.ensure_init()
        except kernels.BackendError as e:
            errors.append(str(e))

    t = threading.Thread(target=work)
    t.start()
    t.join()
    assert errors and "thread" in errors[0]


def test_cli_version_and_info():
    out = subprocess.run([sys.executable, "-m", "vibrotrack.pipeline", "--version"], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.startswith("vibrotrack ")
    out = subprocess.run([sys.executable, "-m", "vibrotrack.pipeline", "info", "--json", "--no-probe"],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert '"taichi": "1.7.4"' in out.stdout


def test_kernel_cache_is_keyed_by_kernel_sources(tmp_path, taichi_arch):
    """Taichi's offline cache can return a changed kernel's old binary: each version of the kernel
    sources gets its own cache directory, and the one in use is that of the installed sources."""
    import taichi as ti

    from vibrotrack.kernels import _backend

    a = _backend.kernel_cache_path(str(tmp_path), [b"kernel v1"])
    assert a == _backend.kernel_cache_path(str(tmp_path), [b"kernel v1"]) and os.path.isdir(a)
    assert _backend.kernel_cache_path(str(tmp_path), [b"kernel v2"]) != a
    for v in range(3, 9):  # only the four most recently used are kept
        _backend.kernel_cache_path(str(tmp_path), [b"kernel v%d" % v])
    assert len(list(tmp_path.glob("vibrotrack-*"))) == 4
    in_use = os.path.normpath(ti.lang.impl.current_cfg().offline_cache_file_path)
    assert os.path.basename(in_use) == os.path.basename(_backend.kernel_cache_path())


def test_cache_under_the_environment_variable_without_a_warning(tmp_path, taichi_arch):
    """With TI_OFFLINE_CACHE_FILE_PATH set, the kernel cache is a directory under it and ti.init
    does not warn that its argument overrides the variable (which is set again after it)."""
    code = ("import os, taichi as ti; from vibrotrack import kernels; kernels.init(%r); "
            "print(ti.lang.impl.current_cfg().offline_cache_file_path); "
            "print(os.environ['TI_OFFLINE_CACHE_FILE_PATH'])" % taichi_arch)
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300,
                         env={**os.environ, "TI_OFFLINE_CACHE_FILE_PATH": str(tmp_path)})
    in_use, env_after = run.stdout.split()[-2:]
    assert os.path.dirname(os.path.normpath(in_use)) == str(tmp_path) and env_after == str(tmp_path)
    assert "overridden" not in run.stdout + run.stderr


def test_compile_options_apply_inside_the_block_only(taichi_arch):
    """compile_options sets Taichi compile-config fields for the launches inside the block and
    restores them after it, also when the block raises."""
    import taichi as ti

    from vibrotrack.kernels import _backend

    cfg = ti.lang.impl.current_cfg()
    before = cfg.cfg_optimization
    with _backend.compile_options(cfg_optimization=not before):
        assert cfg.cfg_optimization is (not before)
    assert cfg.cfg_optimization is before
    with pytest.raises(RuntimeError):
        with _backend.compile_options(cfg_optimization=not before):
            raise RuntimeError("launch failed")
    assert cfg.cfg_optimization is before


def test_frontend_positions_are_memoized_and_unchanged(taichi_arch):
    """init makes Taichi's frontend format each source position once (memoize_frontend_positions):
    a ti.func inlined twice and a static loop visit the same nodes again, and every answer is the
    text Taichi's own formatter gives for that node; compile errors still point at the line."""
    import taichi as ti
    from taichi.lang.ast import ast_transformer_utils

    ctx_type = ast_transformer_utils.ASTTransformerContext
    memoized = ctx_type.get_pos_info
    assert memoized.memoized_by_vibrotrack
    original = memoized.__wrapped__
    seen = []

    def recording(self, node):
        info = memoized(self, node)
        seen.append((self, node, info))
        return info

    @ti.func
    def twice(x):
        y = x * 2.0
        for k in ti.static(range(3)):
            y = y + k
        return y

    @ti.kernel
    def k(a: ti.types.ndarray(dtype=ti.f32, ndim=1)):
        for i in range(a.shape[0]):
            a[i] = twice(a[i]) + twice(1.0)

    ctx_type.get_pos_info = recording
    try:
        a = ti.ndarray(ti.f32, shape=(4,))
        k(a)
    finally:
        ctx_type.get_pos_info = memoized
    assert a.to_numpy().tolist() == [3.0 + 5.0] * 4
    nodes = {(n.lineno, n.col_offset, n.end_lineno, n.end_col_offset, type(n)) for _, n, _ in seen}
    assert len(seen) > len(nodes)  # positions asked for again
    for ctx, node, info in seen:
        assert info == original(ctx, node)

    @ti.kernel
    def broken(a: ti.types.ndarray(dtype=ti.f32, ndim=1)):
        a[0] = undefined_name  # noqa: F821

    with pytest.raises(ti.TaichiNameError) as err:
        broken(a)
    assert f'File "{__file__}"' in str(err.value) and "undefined_name" in str(err.value) and "^" in str(err.value)


def test_vector_width_read_from_cpuinfo_flags(tmp_path):
    from vibrotrack.kernels._backend import cpu_vector_bits, vector_bits_from_cpuinfo

    avx512 = tmp_path / "avx512"
    avx512.write_text("processor\t: 0\nmodel name\t: Xeon\nflags\t\t: fpu sse4_2 avx avx2 fma avx512f avx512bw\n\n"
                      "processor\t: 1\nflags\t\t: fpu\n")
    avx2 = tmp_path / "avx2"
    avx2.write_text("processor\t: 0\nflags\t\t: fpu sse4_2 avx avx2 fma\n")
    assert vector_bits_from_cpuinfo(avx512) == 512
    assert vector_bits_from_cpuinfo(avx2) == 256
    assert vector_bits_from_cpuinfo(tmp_path / "absent") == 256
    assert cpu_vector_bits() in (256, 512)
