"""What machine a benchmark ran on, its estimated floating-point peak, and timing helpers.

Imported by the benchmark scripts in this folder (``python benchmarks/X.py`` puts the folder on
``sys.path``).
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

SHARED = Path(__file__).resolve().parents[2] / "shared"


def _cpuinfo() -> dict[str, str]:
    """The first processor's fields from /proc/cpuinfo ({} where there is none)."""
    try:
        text = Path("/proc/cpuinfo").read_text(encoding="utf-8")
    except OSError:
        return {}
    out: dict[str, str] = {}
    for line in text.split("\n\n", 1)[0].splitlines():
        if ":" in line:
            key, value = line.split(":", 1)
            out[key.strip()] = value.strip()
    return out


def cpu_model() -> str:
    return _cpuinfo().get("model name") or platform.processor() or platform.machine()


def cpu_flags() -> set[str]:
    return set(_cpuinfo().get("flags", "").split())


def cpu_ghz() -> float | None:
    """Clock in GHz: cpufreq's maximum where the kernel exposes it, else /proc/cpuinfo's MHz."""
    try:
        khz = Path("/sys/devices/system/cpu/cpu0/cpufreq/cpuinfo_max_freq").read_text()
        return int(khz) / 1e6
    except (OSError, ValueError):
        pass
    mhz = _cpuinfo().get("cpu MHz")
    return float(mhz) / 1e3 if mhz else None


def cores() -> int:
    """CPUs this process may use."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def peaks() -> dict[str, float]:
    """Estimated peak FLOP/s (1 multiply-add = 2 FLOPs) of this CPU by instruction set.

    fp32 AVX-512: 2 FMA units x 16 lanes x 2 per core and cycle (1-FMA-unit parts have half).
    bf16 AVX512-BF16 (vdpbf16ps): 2 x 32 x 2. bf16 AMX: 1024 FLOPs per core and cycle (Intel's
    "1024 bf16 ops/cycle"). Counts only instruction sets the CPU reports.
    """
    ghz, flags, n = cpu_ghz(), cpu_flags(), cores()
    if ghz is None:
        return {}
    per_cycle = {}
    if "avx512f" in flags:
        per_cycle["fp32 AVX-512"] = 64.0
    elif "avx2" in flags:
        per_cycle["fp32 AVX2"] = 32.0
    if "avx512_bf16" in flags:
        per_cycle["bf16 AVX512-BF16"] = 128.0
    if "amx_bf16" in flags:
        per_cycle["bf16 AMX"] = 1024.0
    return {k: v * n * ghz * 1e9 for k, v in per_cycle.items()}


def describe() -> str:
    """One paragraph: CPU model, cores, clock, relevant ISA flags, torch build and threads."""
    import torch

    flags = sorted(f for f in cpu_flags() if f.startswith(("avx512f", "avx512_bf16", "amx")))
    ghz = cpu_ghz()
    return (f"machine: {cpu_model()}, {cores()} usable cores, "
            f"{'?' if ghz is None else f'{ghz:.2f}'} GHz, flags {' '.join(flags) or '-'}; "
            f"torch {torch.__version__} ({torch.backends.cpu.get_cpu_capability()}), "
            f"{torch.get_num_threads()} threads; python {platform.python_version()}")


def best_of(fn: Callable[[], object], repeat: int) -> float:
    """Minimum wall time of ``repeat`` calls after one warm-up call (CUDA work is waited for)."""
    import torch

    def timed() -> float:
        t = time.perf_counter()
        fn()
        if torch.cuda.is_available():
            torch.cuda.synchronize()
        return time.perf_counter() - t

    timed()
    return min(timed() for _ in range(max(1, repeat)))


def photo(size: tuple[int, int]) -> np.ndarray:
    """A real photograph (Penn-Fudan FudanPed00001) resized to ``size`` = (W, H), or seeded noise
    where ../shared is missing."""
    from objchange.core.image import read_image
    from objchange.core.resize import resize_rgb

    path = SHARED / "data/PennFudanPed/PNGImages/FudanPed00001.png"
    if path.is_file():
        return resize_rgb(read_image(path), size)
    return np.random.default_rng(0).integers(0, 256, (size[1], size[0], 3), dtype=np.uint8)
