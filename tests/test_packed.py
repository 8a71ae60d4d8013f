"""objchange.components.packed: pre-packed oneDNN convolutions equal PyTorch's eager modules."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from cpu import needs_cpu_bf16
from objchange.components.packed import PackedConv2d, can_pack, pack_sequential

pytestmark = pytest.mark.skipif(not can_pack(), reason="this PyTorch has no oneDNN")


def _net() -> nn.Sequential:
    torch.manual_seed(0)
    return nn.Sequential(
        nn.Conv2d(3, 16, 3, padding=1), nn.ReLU(inplace=True),
        nn.Conv2d(16, 16, 3, stride=2, padding=1, groups=4), nn.LeakyReLU(0.1),
        nn.MaxPool2d(2, 2),
        nn.Conv2d(16, 8, 1), nn.Sigmoid(),  # not fusable: kept as a module
        nn.Conv2d(8, 4, 3, padding=1, bias=False),
    ).eval()


def test_fp32_equals_eager_for_any_input_shape() -> None:
    net = _net()
    packed = pack_sequential(net, dtype=torch.float32)
    assert [type(m).__name__ for m in packed] == ["PackedConv2d", "PackedConv2d", "MaxPool2d",
                                                  "PackedConv2d", "Sigmoid", "PackedConv2d"]
    with torch.inference_mode():
        for shape in ((1, 3, 32, 48), (2, 3, 64, 32)):  # packed for the first, run on both
            x = torch.randn(shape).contiguous(memory_format=torch.channels_last)
            torch.testing.assert_close(packed(x), net(x), atol=1e-5, rtol=1e-5)


@needs_cpu_bf16
def test_bf16_equals_autocast() -> None:
    net = _net()
    packed = pack_sequential(net, dtype=torch.bfloat16)
    x = torch.randn(1, 3, 40, 40).contiguous(memory_format=torch.channels_last)
    with torch.inference_mode():
        with torch.autocast("cpu", dtype=torch.bfloat16):
            want = net(x).float()
        got = packed(x.to(torch.bfloat16)).float()
    torch.testing.assert_close(got, want, atol=2e-2, rtol=2e-2)


def test_unfusable_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="activation: expected None, ReLU or LeakyReLU"):
        PackedConv2d(nn.Conv2d(3, 4, 3), nn.GELU(), dtype=torch.float32)
    with pytest.raises(ValueError, match="conv: expected numeric zero padding"):
        PackedConv2d(nn.Conv2d(3, 4, 3, padding="same"), None, dtype=torch.float32)
