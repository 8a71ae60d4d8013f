"""Skip marks for tests of CPU-specific kernels: they run where the CPU has the kernels and are
skipped, with the missing CPU features as the reason, elsewhere."""

from __future__ import annotations

import pytest

from objchange.components.hardware import cpu_flags, missing_bf16_features

_MISSING_BF16 = missing_bf16_features(cpu_flags())

#: For tests that run PyTorch's bf16 CPU kernels.
needs_cpu_bf16 = pytest.mark.skipif(
    _MISSING_BF16 is not None, reason=f"this CPU lacks what bf16 kernels need: {_MISSING_BF16}")

#: For tests of what a CPU without bf16 kernels says.
lacks_cpu_bf16 = pytest.mark.skipif(_MISSING_BF16 is None,
                                    reason="this CPU runs bf16 kernels")
