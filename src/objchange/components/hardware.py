"""Where the CNNs run and in what precision, decided without importing PyTorch where the
installed files and the CPU's flags answer (a run whose every component is stored needs only the
fingerprints, which name device and precision). The models use the same answers when they load,
so a fingerprint always describes what would run.
"""

from __future__ import annotations

import importlib.util
import re
from functools import cache
from pathlib import Path
from typing import Literal, get_args

Device = Literal["auto", "cpu", "cuda"]
DEVICES: tuple[Device, ...] = get_args(Device)
Precision = Literal["auto", "fp32", "bf16"]
PRECISIONS: tuple[Precision, ...] = get_args(Precision)

#: CPU flags (Linux /proc/cpuinfo names) of native bf16 matrix arithmetic.
BF16_CPU_FLAGS = frozenset({"amx_tile", "avx512_bf16"})
#: The sets of CPU flags of which oneDNN's bf16 kernels need one (emulated on AVX-512 without
#: native bf16): all of AVX512BW, VL and DQ, or AVX-NE-CONVERT.
BF16_RUNNABLE_FLAGS: tuple[frozenset[str], ...] = (
    frozenset({"avx512bw", "avx512vl", "avx512dq"}), frozenset({"avx_ne_convert"}))


@cache
def torch_cuda_build() -> bool | None:
    """Whether the installed PyTorch is a CUDA build, read from its ``torch/version.py``
    (``cuda = None`` in CPU builds); None when that file cannot tell."""
    spec = importlib.util.find_spec("torch")
    if spec is None or spec.origin is None:
        return None
    try:
        text = (Path(spec.origin).parent / "version.py").read_text(encoding="utf-8")
    except OSError:
        return None
    found = re.search(r"^cuda\s*(?::[^=\n]*)?=\s*(\S.*?)\s*$", text, re.MULTILINE)
    if found is None:
        return None
    return found.group(1) != "None"


@cache
def cpu_flags() -> frozenset[str] | None:
    """The CPU's feature flags from ``/proc/cpuinfo`` (Linux); None where it cannot be read."""
    try:
        text = Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace")
    except OSError:
        return None
    found = re.search(r"^flags\s*:\s*(.*)$", text, re.MULTILINE)
    return None if found is None else frozenset(found.group(1).split())


def missing_bf16_features(flags: frozenset[str] | None) -> str | None:
    """The CPU features a CPU with ``flags`` lacks for PyTorch's bf16 kernels (oneDNN needs
    AVX512BW, AVX512DQ and AVX512VL, or AVX-NE-CONVERT; one readable phrase), or None
    when it can run them (or when the flags are unknown: PyTorch then decides)."""
    if flags is None or any(need <= flags for need in BF16_RUNNABLE_FLAGS):
        return None
    missing = sorted(BF16_RUNNABLE_FLAGS[0] - flags)
    return f"{', '.join(f.upper() for f in missing)} (or AVX-NE-CONVERT)"


def cpu_runs_bf16() -> bool:
    """Whether this CPU can run PyTorch's bf16 CPU kernels (see :func:`missing_bf16_features`)."""
    return missing_bf16_features(cpu_flags()) is None


def check_bf16_runs(device: str, *, name: str = "precision") -> None:
    """ValueError naming ``name`` and the missing CPU features when bf16 is asked for on a CPU
    that cannot run it (``device`` "cpu"); nothing otherwise."""
    if device != "cpu":
        return
    missing = missing_bf16_features(cpu_flags())
    if missing is not None:
        raise ValueError(f"{name}: 'bf16' needs CPU features this CPU lacks: {missing}; use "
                         "'fp32' or 'auto'")


def resolve_device(device: Device) -> Literal["cpu", "cuda"]:
    """"cpu" or "cuda" for a device choice; "auto" is CUDA when available. A CPU build of
    PyTorch answers without torch being imported."""
    if device not in DEVICES:
        raise ValueError(f"device: expected one of {list(DEVICES)}, got {device!r}")
    if device == "cpu":
        return "cpu"
    if torch_cuda_build() is False:
        available = False
    else:
        import torch

        available = torch.cuda.is_available()
    if device == "cuda" and not available:
        raise ValueError("device: 'cuda' requested but torch sees no CUDA device; use 'cpu' "
                         "or 'auto'")
    return "cuda" if available else "cpu"


def resolve_precision(precision: Precision, device: str) -> Literal["fp32", "bf16"]:
    """"fp32" or "bf16"; "auto" is bf16 where the hardware runs it natively (CPU: AVX512-BF16 or
    AMX, from the CPU's flags where they can be read, else torch's checks; CUDA:
    ``torch.cuda.is_bf16_supported()``). An explicit "bf16" on a CPU that cannot run it is a
    ValueError naming the missing CPU features (:func:`check_bf16_runs`)."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision: expected one of {list(PRECISIONS)}, got {precision!r}")
    if precision != "auto":
        if precision == "bf16":
            check_bf16_runs(device)
        return precision
    flags = cpu_flags()
    if device == "cpu" and flags is not None:
        return "bf16" if flags & BF16_CPU_FLAGS else "fp32"
    import torch

    if device == "cuda":
        return "bf16" if torch.cuda.is_bf16_supported() else "fp32"
    native = (getattr(torch.cpu, "_is_amx_tile_supported", lambda: False)()
              or getattr(torch.cpu, "_is_avx512_bf16_supported", lambda: False)())
    return "bf16" if native else "fp32"
