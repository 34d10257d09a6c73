"""Build and call native CPU kernels through ctypes: the blend kernel (``blend_kernel.c``) here, and
any other C source via :func:`load_library` (the language field's hash-grid kernel uses it).

A C source is compiled once per machine with the system C compiler (``$CC`` or ``cc``; about a
second) into ``$XDG_CACHE_HOME/legs/`` (default ``~/.cache/legs``), named by a hash of the source
and flags so an edit rebuilds it; the build is written to a temporary name and renamed, so
concurrent processes never load a half-written library. :func:`available` is False (and the
torch kernels are used) when no compiler works; the reason is in :func:`unavailable_reason`.

Tiles are independent, so a call splits them over ``torch.get_num_threads()`` Python threads;
ctypes releases the GIL while the C code runs.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
import tempfile
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import torch

_SOURCE = Path(__file__).with_name("blend_kernel.c")
_FLAGS = ["-O3", "-march=native", "-fPIC", "-shared", "-std=c99"]
_lock = threading.Lock()
_state: dict[str, object] = {}


def _cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "legs"


def _compile(source: Path) -> ctypes.CDLL:
    cc = os.environ.get("CC", "cc")
    src = source.read_bytes()
    digest = hashlib.sha256(src + " ".join([cc, *_FLAGS]).encode()).hexdigest()[:16]
    lib_path = _cache_dir() / f"{source.stem}_{digest}.so"
    if not lib_path.is_file():
        lib_path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(suffix=".so", dir=lib_path.parent)
        os.close(fd)
        try:
            subprocess.run(
                [cc, *_FLAGS, str(source), "-o", tmp, "-lm"], check=True, capture_output=True, timeout=120
            )
            os.replace(tmp, lib_path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    return ctypes.CDLL(str(lib_path))


def load_library(source: Path, signatures: dict[str, tuple[int, int]]) -> ctypes.CDLL | None:
    """The compiled ``source`` (built on the first call, then cached), or None when it cannot be built
    (the reason is then in :func:`unavailable_reason`). ``signatures``: function name -> (number of
    leading int64 arguments, number of pointer arguments that follow); every function returns void."""
    key = str(source)
    with _lock:
        if key not in _state:
            try:
                lib = _compile(source)
                for name, (n_int, n_ptr) in signatures.items():
                    fn = getattr(lib, name)
                    fn.argtypes = [ctypes.c_int64] * n_int + [ctypes.c_void_p] * n_ptr
                    fn.restype = None
                _state[key] = lib
            except (OSError, subprocess.SubprocessError, AttributeError) as exc:
                detail = getattr(exc, "stderr", b"") or b""
                _state[key] = None
                _state["reason"] = f"{type(exc).__name__}: {exc} {detail.decode(errors='replace')[:500]}"
        return _state[key]  # type: ignore[return-value]


_SIGNATURES = {"blend_forward": (5, 8), "blend_backward": (5, 13), "blend_weights": (4, 9)}


def _lib() -> ctypes.CDLL | None:
    return load_library(_SOURCE, _SIGNATURES)


def available() -> bool:
    """True when the native blend kernel is built (builds it on the first call)."""
    return _lib() is not None


def unavailable_reason() -> str | None:
    """Why a native kernel could not be built (None when it was, or was not tried yet)."""
    return _state.get("reason")  # type: ignore[return-value]


_pool: ThreadPoolExecutor | None = None


def run_chunks(fn, num_tiles: int, args: list) -> None:
    """Run ``fn(t0, t1, *args)`` over [0, num_tiles) (tiles, pixels, points: independent items) in
    up to torch.get_num_threads() threads."""
    global _pool
    workers = max(1, min(torch.get_num_threads(), os.cpu_count() or 1, num_tiles))
    if workers == 1:
        fn(0, num_tiles, *args)
        return
    with _lock:
        if _pool is None:
            _pool = ThreadPoolExecutor(max_workers=os.cpu_count() or 1, thread_name_prefix="splat-blend")
    # Interleaved chunks balance the load (busy tiles cluster in image regions).
    bounds = [round(num_tiles * k / (4 * workers)) for k in range(4 * workers + 1)]
    futures = [_pool.submit(fn, bounds[k], bounds[k + 1], *args) for k in range(4 * workers)]
    for f in futures:
        f.result()


def _ptr(t: torch.Tensor) -> int:
    return t.data_ptr()


def forward(pix, uv, conics, opacities, values) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Contiguous float32 CPU inputs as in ``blend_tiles`` -> (out (T, P, C), T_final (T, P),
    n_used (T, P) int32)."""
    lib = _lib()
    t, p, _ = pix.shape
    m, c = uv.shape[1], values.shape[2]
    out = torch.empty(t, p, c)
    t_final = torch.empty(t, p)
    n_used = torch.empty(t, p, dtype=torch.int32)
    args = [p, m, c, *map(_ptr, (pix, uv, conics, opacities, values, out, t_final, n_used))]
    run_chunks(lib.blend_forward, t, args)
    return out, t_final, n_used


def backward(pix, uv, conics, opacities, values, t_final, n_used, g_out, g_t) -> tuple[torch.Tensor, ...]:
    """Gradients (g_uv, g_conics, g_opacities, g_values) of the forward's outputs; contiguous inputs."""
    lib = _lib()
    t, p, _ = pix.shape
    m, c = uv.shape[1], values.shape[2]
    g_uv, g_conics = torch.zeros(t, m, 2), torch.zeros(t, m, 3)
    g_opacities, g_values = torch.zeros(t, m), torch.zeros(t, m, c)
    tensors = (pix, uv, conics, opacities, values, t_final, n_used, g_out, g_t, g_uv, g_conics)
    args = [p, m, c, *map(_ptr, (*tensors, g_opacities, g_values))]
    run_chunks(lib.blend_backward, t, args)
    return g_uv, g_conics, g_opacities, g_values


def weights(pix, tile, uv, conics, opacities, max_per_pixel: int) -> tuple[torch.Tensor, ...]:
    """Blend weights at chosen pixels (contiguous inputs as in ``blend.pixel_weights``) -> (slot (P, K)
    int32, weight (P, K), count (P,) int32, T_final (P,))."""
    lib = _lib()
    p, m = pix.shape[0], uv.shape[1]
    slot = torch.zeros(p, max_per_pixel, dtype=torch.int32)
    w = torch.zeros(p, max_per_pixel)
    count = torch.empty(p, dtype=torch.int32)
    t_final = torch.empty(p)
    tensors = (pix, tile, uv, conics, opacities, slot, w, count, t_final)
    run_chunks(lib.blend_weights, p, [m, max_per_pixel, *map(_ptr, tensors)])
    return slot, w, count, t_final
