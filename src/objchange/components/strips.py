"""Running the first layers of a CNN on horizontal strips of the image, so that their
activations stay in the CPU's cache (VGG-16's first blocks are bound by memory traffic).

:class:`RowStrips` runs a chain of 3 x 3 "same" convolutions (stride 1) and 2 x 2 max pools
(stride 2) strip by strip: each strip is read with the halo rows its receptive field needs,
every layer's output is cut to the rows the next layer needs (pools stay aligned to even rows),
and the outputs are concatenated; the result equals one pass over the whole image.
:class:`MaxPool2x2` is a 2 x 2 max pool over channels-last tensors made of two element-wise
maxima.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn


class MaxPool2x2(nn.Module):
    """2 x 2 max pool, stride 2, of an (N, C, H, W) channels-last tensor with even H and W."""

    def forward(self, x: Tensor) -> Tensor:
        n, c, h, w = x.shape
        if h % 2 or w % 2:
            raise ValueError(f"x: expected even height and width, got {h} x {w}")
        v = x.permute(0, 2, 3, 1).reshape(n, h // 2, 2, w // 2, 2 * c)
        rows = torch.maximum(v[:, :, 0], v[:, :, 1])  # (N, H/2, W/2, 2C): the two columns
        return torch.maximum(rows[..., :c], rows[..., c:]).permute(0, 3, 1, 2)


def _row_kind(layer: nn.Module) -> str:
    """"pool" for a :class:`MaxPool2x2`, "conv" for a 3 x 3 convolution with stride 1, padding 1
    and dilation 1 (a Conv2d or a pre-packed one); a ValueError for any other layer."""
    if isinstance(layer, MaxPool2x2):
        return "pool"
    weight = getattr(layer, "weight", None)
    if (isinstance(weight, Tensor) and weight.ndim == 4 and tuple(weight.shape[2:]) == (3, 3)
            and [list(getattr(layer, a, ())) for a in ("padding", "stride", "dilation")]
            == [[1, 1], [1, 1], [1, 1]]):
        return "conv"
    raise ValueError(f"layers: expected 3 x 3 stride-1 padding-1 convolutions and MaxPool2x2, "
                     f"got {type(layer).__name__}")


class RowStrips(nn.Module):
    """``layers`` (a chain of 3 x 3 "same" convolutions and 2 x 2 max pools) run on strips of
    ``rows`` output rows at a time; the same values as running them on the whole input.

    Args:
        layers: the chain, each layer taking and returning (N, C, H, W) channels-last tensors.
        rows: output rows per strip (at the chain's output resolution) of one image; a batch of
            N images takes ``rows // N`` (at least 1), so a strip's activations keep one size.
    """

    def __init__(self, layers: Sequence[nn.Module], *, rows: int) -> None:
        super().__init__()
        if int(rows) != rows or rows < 1:
            raise ValueError(f"rows: expected a positive integer, got {rows!r}")
        self.kinds = [_row_kind(layer) for layer in layers]
        self.layers = nn.ModuleList(layers)
        self.rows = int(rows)

    def _needed(self, start: int, stop: int, height: int) -> list[tuple[int, int]]:
        """The input rows each layer needs (clipped to the image) for output rows
        [start, stop) of the chain; ``height`` is the input height."""
        heights = [height]
        for kind in self.kinds:
            heights.append(heights[-1] // 2 if kind == "pool" else heights[-1])
        needed = [(start, stop)]
        for kind, h_in in zip(reversed(self.kinds), reversed(heights[:-1]), strict=True):
            a, b = needed[0]
            a, b = (2 * a, 2 * b) if kind == "pool" else (a - 1, b + 1)
            needed.insert(0, (max(0, a), min(h_in, b)))
        return needed

    def forward(self, x: Tensor) -> Tensor:
        height = int(x.shape[2])
        out_height = height >> sum(kind == "pool" for kind in self.kinds)
        step = max(1, self.rows // int(x.shape[0]))
        parts = []
        for start in range(0, out_height, step):
            needed = self._needed(start, min(out_height, start + step), height)
            lo, hi = needed[0]
            y = x[:, :, lo:hi].contiguous(memory_format=torch.channels_last)
            for layer, kind, (a, b) in zip(self.layers, self.kinds, needed[1:], strict=True):
                y = layer(y)
                lo, hi = (lo // 2, hi // 2) if kind == "pool" else (lo, hi)
                if (a, b) != (lo, hi):
                    y = y[:, :, a - lo:b - lo]
                    lo, hi = a, b
            parts.append(y)
        return torch.cat(parts, dim=2).contiguous(memory_format=torch.channels_last)
