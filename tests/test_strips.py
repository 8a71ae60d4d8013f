"""objchange.components.strips: a chain of 3 x 3 convolutions and 2 x 2 pools run on row strips
gives the values of one pass over the whole input; the strided max pool equals PyTorch's."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
import torch.nn.functional as F
from torch import nn

from cpu import needs_cpu_bf16
from objchange.components.packed import can_pack, pack_sequential
from objchange.components.strips import MaxPool2x2, RowStrips


def chain() -> list[nn.Module]:
    torch.manual_seed(0)
    return [nn.Conv2d(3, 8, 3, padding=1), nn.ReLU(), nn.Conv2d(8, 8, 3, padding=1),
            MaxPool2x2(), nn.Conv2d(8, 16, 3, padding=1), MaxPool2x2(),
            nn.Conv2d(16, 16, 3, padding=1)]


def whole(layers: list[nn.Module], x: torch.Tensor) -> torch.Tensor:
    for layer in layers:
        x = layer(x)
    return x


@pytest.mark.parametrize("dtype", [torch.float32, torch.bfloat16])
def test_max_pool_equals_pytorch(dtype: torch.dtype) -> None:
    x = torch.randn(2, 5, 12, 18).to(dtype).contiguous(memory_format=torch.channels_last)
    assert torch.equal(MaxPool2x2()(x), F.max_pool2d(x, 2, 2))
    with pytest.raises(ValueError, match=r"expected even height and width, got 7 x 18"):
        MaxPool2x2()(x[:, :, :7])


@pytest.mark.parametrize(("height", "rows"), [(32, 1), (32, 3), (40, 4), (64, 5), (24, 100)])
def test_strips_equal_one_pass(height: int, rows: int) -> None:
    layers = chain()
    convs = [m for m in layers if not isinstance(m, nn.ReLU)]  # ReLU is no row layer
    x = torch.randn(1, 3, height, 20).contiguous(memory_format=torch.channels_last)
    with torch.inference_mode():
        want = whole(convs, x)
        got = RowStrips(convs, rows=rows)(x)
    assert got.shape == want.shape
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-5)


def test_other_layers_and_bad_rows_are_refused() -> None:
    with pytest.raises(ValueError, match=r"expected 3 x 3 stride-1 padding-1 convolutions"):
        RowStrips([nn.Conv2d(3, 3, 3, stride=2, padding=1)], rows=4)
    with pytest.raises(ValueError, match=r"expected 3 x 3 stride-1 padding-1 convolutions"):
        RowStrips([nn.MaxPool2d(2, 2)], rows=4)
    with pytest.raises(ValueError, match=r"rows: expected a positive integer, got 0"):
        RowStrips([MaxPool2x2()], rows=0)


@pytest.mark.slow
@pytest.mark.skipif(not can_pack(), reason="this PyTorch has no oneDNN")
@pytest.mark.parametrize("precision", [pytest.param("bf16", marks=needs_cpu_bf16), "fp32"])
def test_vgg16_maps_are_those_of_the_unstriped_network(shared_dir: Path, precision: str) -> None:
    """The LCF engine (packed, first two blocks on strips) gives exactly the maps of the packed
    stack run on the whole image (the oracle), on a real photo, in bf16 and fp32."""
    import numpy as np

    from objchange.components.backbone import preprocess
    from objchange.components.lcf import LCFExtractor, l2_normalise_cells
    from objchange.core.prepare import prepare_image

    image = prepare_image(shared_dir / "data/PennFudanPed/PNGImages/FudanPed00001.png")
    dtype = torch.bfloat16 if precision == "bf16" else torch.float32
    ex = LCFExtractor(device="cpu", precision=precision, engine="torch")  # type: ignore[arg-type]
    net = ex.net
    plain = pack_sequential(nn.Sequential(*list(net.features)[:31]), dtype=dtype)
    x = preprocess(image.working[None], net.preprocessing).to(dtype).contiguous(
        memory_format=torch.channels_last)
    with torch.inference_mode():
        want = l2_normalise_cells(plain(x).float()).numpy()
    assert np.array_equal(ex.run_batch(image.working[None]), want)
