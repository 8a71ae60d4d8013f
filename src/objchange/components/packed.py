"""CPU inference with pre-packed oneDNN convolution weights and fused activations.

PyTorch's eager ``Conv2d`` on the CPU re-orders its weight into oneDNN's blocked layout on every
call and runs the activation as a separate pass over memory. :class:`PackedConv2d` orders the
weight once (``torch.ops.mkldnn._reorder_convolution_weight``, what inductor's freezing does) and
runs the convolution with the activation as a oneDNN post-op
(``torch.ops.mkldnn._convolution_pointwise``). Inputs are channels-last tensors of the packed
dtype (float32 or bfloat16; bf16 runs on AMX / AVX512-BF16). Results equal the eager module's
(the same oneDNN kernels; bf16 rounding as under autocast).

:func:`pack_sequential` rewrites an ``nn.Sequential`` of convolutions, ReLUs / LeakyReLUs and
pools; :func:`can_pack` says whether this PyTorch build has the operators.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn


def can_pack() -> bool:
    """Whether this PyTorch has oneDNN and the packed-convolution operators."""
    ops = getattr(torch.ops, "mkldnn", None)
    return (bool(torch._C._has_mkldnn)
            and hasattr(ops, "_reorder_convolution_weight")
            and hasattr(ops, "_convolution_pointwise"))


class PackedConv2d(nn.Module):
    """A Conv2d (and the activation after it) with its weight pre-packed for oneDNN.

    Args:
        conv: the convolution (its weights are copied, cast to ``dtype``).
        activation: None, ``nn.ReLU`` or ``nn.LeakyReLU`` (fused as a post-op).
        dtype: torch.float32 or torch.bfloat16.

    The weight is packed on the first call, for that input's shape (later shapes run too).
    """

    def __init__(self, conv: nn.Conv2d, activation: nn.Module | None, *,
                 dtype: torch.dtype) -> None:
        super().__init__()
        if conv.padding_mode != "zeros" or isinstance(conv.padding, str):
            raise ValueError(f"conv: expected numeric zero padding, got {conv.padding!r} "
                             f"({conv.padding_mode})")
        if activation is None:
            self.attr, self.scalars = "none", []
        elif isinstance(activation, nn.LeakyReLU):
            self.attr, self.scalars = "leaky_relu", [float(activation.negative_slope)]
        elif isinstance(activation, nn.ReLU):
            self.attr, self.scalars = "relu", []
        else:
            raise ValueError(f"activation: expected None, ReLU or LeakyReLU, got "
                             f"{type(activation).__name__}")
        self.padding = [int(p) for p in conv.padding]
        self.stride = [int(s) for s in conv.stride]
        self.dilation = [int(d) for d in conv.dilation]
        self.groups = int(conv.groups)
        self.weight = conv.weight.detach().to(dtype)
        self.bias = None if conv.bias is None else conv.bias.detach().to(dtype)
        self.packed: Tensor | None = None

    def forward(self, x: Tensor) -> Tensor:
        if self.packed is None:
            with torch.no_grad():
                self.packed = torch.ops.mkldnn._reorder_convolution_weight(
                    self.weight, self.padding, self.stride, self.dilation, self.groups,
                    list(x.shape))
        out: Tensor = torch.ops.mkldnn._convolution_pointwise(
            x, self.packed, self.bias, self.padding, self.stride, self.dilation, self.groups,
            self.attr, self.scalars, "")
        return out


def pack_sequential(seq: nn.Sequential, *, dtype: torch.dtype) -> nn.Sequential:
    """``seq`` with every Conv2d (and a ReLU / LeakyReLU right after it) replaced by a
    :class:`PackedConv2d`; other modules are kept. Indices change where activations merge, so
    slice the original before packing."""
    out: list[nn.Module] = []
    modules = list(seq)
    i = 0
    while i < len(modules):
        m = modules[i]
        if isinstance(m, nn.Conv2d):
            nxt = modules[i + 1] if i + 1 < len(modules) else None
            act = nxt if isinstance(nxt, nn.ReLU | nn.LeakyReLU) else None
            out.append(PackedConv2d(m, act, dtype=dtype))
            i += 2 if act is not None else 1
        else:
            out.append(m)
            i += 1
    return nn.Sequential(*out)
