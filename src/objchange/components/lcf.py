"""Local convolutional features (LCFs): image -> L2-normalised conv feature map with its stride.

An image of any size (RGB uint8; grayscale / RGBA / 16-bit are converted by
:func:`objchange.core.image.read_image`) is resized to the working size
(:func:`objchange.core.resize.working_size`: longer side ``long_side`` = 1024, aspect kept, both
sides multiples of 32) and run through the backbone. VGG-16's pool5 of a 1024 x 768 working image
is a 512 x 24 x 32 map with stride 32 (exact, because the sides are multiples of 32); conv5_3 has
stride 16. Each cell vector is divided by its L2 norm (a zero vector stays zero).

The feature map is in **working-image** pixels. :class:`LCFResult` carries the original and the
working size; ``result.to_working(boxes)`` maps boxes from the original image's pixels onto the map.

Precision: "auto" picks bf16 autocast on CPUs with AVX512-BF16 or AMX and on CUDA devices that
support bf16, else fp32; every run uses channels-last memory. Measured on this project's CPU
(Xeon with AMX, 2 cores, VGG-16 at 1024 x 768): fp32 3.6 s, fp32 channels-last 2.0-2.8 s, bf16
autocast 1.6 s, bf16 channels-last 0.53 s per image; bf16 cell vectors have cosine > 0.999 with
fp32 (mean 0.99994). EfficientNet-Lite0: fp32 0.26 s, bf16 0.11 s, cosine min 0.994, mean 0.9991
(``benchmarks/bench_lcf.py``; timings noisy, 2 shared cores).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal, get_args

import numpy as np
from numpy.typing import NDArray

from objchange.core.image import ImageInput, read_image
from objchange.core.integral import FeatureMap
from objchange.core.resize import DEFAULT_LONG_SIDE, resize_rgb, working_size

if TYPE_CHECKING:
    import torch

    from objchange.core.boxes import Boxes
    from objchange.io.weights import ResolvedFile

BackboneName = Literal["vgg16", "efficientnet-lite0"]
BACKBONES: tuple[BackboneName, ...] = get_args(BackboneName)
Device = Literal["auto", "cpu", "cuda"]
DEVICES: tuple[Device, ...] = get_args(Device)
Precision = Literal["auto", "fp32", "bf16"]
PRECISIONS: tuple[Precision, ...] = get_args(Precision)
DEFAULT_LAYERS: dict[BackboneName, str] = {"vgg16": "pool5", "efficientnet-lite0": "stage7"}


@dataclass(frozen=True, eq=False)
class LCFResult:
    """LCFs of one image.

    Attributes:
        features: (C, h, w) float32 map in working-image pixels, stride 32 (16 for conv5_3); every
            cell vector has unit L2 norm (or is zero).
        image_size: (width, height) of the input image.
        working_size: (width, height) the image was resized to before the network.
    """

    features: FeatureMap
    image_size: tuple[int, int]
    working_size: tuple[int, int]

    @property
    def scale(self) -> tuple[float, float]:
        """(sx, sy): working-image pixels per input-image pixel."""
        return (self.working_size[0] / self.image_size[0],
                self.working_size[1] / self.image_size[1])

    def to_working(self, boxes: Boxes) -> Boxes:
        """Boxes in input-image pixels mapped to working-image pixels (the map's frame)."""
        return boxes.scaled(*self.scale)


def resolve_device(device: Device) -> str:
    """"cpu" or "cuda" for a device choice; "auto" is CUDA when available."""
    import torch

    if device not in DEVICES:
        raise ValueError(f"device: expected one of {list(DEVICES)}, got {device!r}")
    if device == "cuda" and not torch.cuda.is_available():
        raise ValueError("device: 'cuda' requested but torch sees no CUDA device; use 'cpu' "
                         "or 'auto'")
    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    return device


def resolve_precision(precision: Precision, device: str) -> Literal["fp32", "bf16"]:
    """"fp32" or "bf16"; "auto" is bf16 where the hardware runs it natively (CPU: AVX512-BF16 or
    AMX; CUDA: ``torch.cuda.is_bf16_supported()``)."""
    import torch

    if precision not in PRECISIONS:
        raise ValueError(f"precision: expected one of {list(PRECISIONS)}, got {precision!r}")
    if precision != "auto":
        return precision
    if device == "cuda":
        return "bf16" if torch.cuda.is_bf16_supported() else "fp32"
    native = (getattr(torch.cpu, "_is_amx_tile_supported", lambda: False)()
              or getattr(torch.cpu, "_is_avx512_bf16_supported", lambda: False)())
    return "bf16" if native else "fp32"


def l2_normalise_cells(maps: torch.Tensor) -> torch.Tensor:
    """(N, C, h, w) maps with every (N, :, i, j) vector divided by its L2 norm (zeros stay 0)."""
    import torch

    norms = torch.linalg.vector_norm(maps, dim=1, keepdim=True)
    return maps / torch.clamp(norms, min=torch.finfo(maps.dtype).tiny)


class LCFExtractor:
    """A loaded backbone that turns images into :class:`LCFResult` s.

    Args:
        backbone: "vgg16" (default) or "efficientnet-lite0".
        layer: VGG-16 "pool5" (default, stride 32) or "conv5_3" (stride 16); Lite0 "stage7"
            (default, 320 channels) or "head" (1280 channels), both stride 32.
        weights: a weights file; default ``$OBJCHANGE_<MODEL>_WEIGHTS`` or the packaged file
            (:mod:`objchange.io.weights`). VGG-16 accepts .onnx (Keras export), torchvision .pth and
            Keras .h5; the preprocessing follows the file's format.
        device: "auto" (CUDA if available), "cpu" or "cuda".
        precision: "auto", "fp32" or "bf16" (autocast); see the module docstring.
        long_side: the working size's longer side (a multiple of 32).
        batch_size: images per forward pass in :meth:`extract_many`.
    """

    def __init__(
        self,
        *,
        backbone: BackboneName = "vgg16",
        layer: str | None = None,
        weights: str | Path | None = None,
        device: Device = "auto",
        precision: Precision = "auto",
        long_side: int = DEFAULT_LONG_SIDE,
        batch_size: int = 4,
    ) -> None:
        import torch

        from objchange.components import backbone as bb
        from objchange.io.weights import resolve

        if backbone not in BACKBONES:
            raise ValueError(f"backbone: expected one of {list(BACKBONES)}, got {backbone!r}")
        if int(batch_size) != batch_size or batch_size < 1:
            raise ValueError(f"batch_size: expected a positive integer, got {batch_size!r}")
        if int(long_side) != long_side or long_side < 32 or long_side % 32:
            raise ValueError(f"long_side: expected a positive multiple of 32, got {long_side!r}")
        self.backbone: BackboneName = backbone
        self.layer = DEFAULT_LAYERS[backbone] if layer is None else layer
        self.weights: ResolvedFile = resolve(backbone, "weights", path=weights)
        net: bb.VGG16Features | bb.EfficientNetLite0
        if backbone == "vgg16":
            net = bb.build_vgg16(bb.read_vgg16_weights(self.weights.path))
        else:
            net = bb.build_efficientnet_lite0(self.weights.path)
        if self.layer not in net.layers:
            raise ValueError(f"layer: expected one of {list(net.layers)} for {backbone}, "
                             f"got {self.layer!r}")
        self.stride = float(net.layers[self.layer][1])
        self.device = resolve_device(device)
        self.precision = resolve_precision(precision, self.device)
        self.long_side = int(long_side)
        self.batch_size = int(batch_size)
        net.to(self.device)
        net.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        self.net = net

    @property
    def preprocessing(self) -> str:
        """The input normalisation of the loaded weights ("caffe", "torch" or "lite")."""
        return str(self.net.preprocessing)

    def run_batch(self, images: NDArray[np.uint8]) -> NDArray[np.float32]:
        """(N, H, W, 3) RGB uint8 images of one size, already at the working size, to
        (N, C, H / stride, W / stride) float32 L2-normalised maps."""
        import torch

        from objchange.components.backbone import preprocess

        x = preprocess(images, self.net.preprocessing).to(self.device)
        x = x.contiguous(memory_format=torch.channels_last)
        with torch.inference_mode(), torch.autocast(
            self.device, dtype=torch.bfloat16, enabled=self.precision == "bf16"
        ):
            out = self.net(x, self.layer)
        maps = l2_normalise_cells(out.float()).contiguous()
        return maps.cpu().numpy().astype(np.float32, copy=False)

    def extract(self, image: ImageInput) -> LCFResult:
        """LCFs of one image (path or array)."""
        return self.extract_many([image])[0]

    def extract_many(self, images: Sequence[ImageInput]) -> list[LCFResult]:
        """LCFs of many images, in order; images with the same working size share forward passes
        of up to ``batch_size``."""
        if isinstance(images, str | Path | np.ndarray):
            raise TypeError(f"images: expected a sequence of images, got {type(images).__name__}")
        prepared: list[tuple[NDArray[np.uint8], tuple[int, int], tuple[int, int]]] = []
        for k, img in enumerate(images):
            rgb = read_image(img, name=f"images[{k}]")
            size = (int(rgb.shape[1]), int(rgb.shape[0]))
            work = working_size(*size, long_side=self.long_side)
            prepared.append((resize_rgb(rgb, work), size, work))
        results: list[LCFResult | None] = [None] * len(prepared)
        by_size: dict[tuple[int, int], list[int]] = {}
        for k, (_, _, work) in enumerate(prepared):
            by_size.setdefault(work, []).append(k)
        for idxs in by_size.values():
            for start in range(0, len(idxs), self.batch_size):
                chunk = idxs[start:start + self.batch_size]
                maps = self.run_batch(np.stack([prepared[k][0] for k in chunk]))
                for k, fmap in zip(chunk, maps, strict=True):
                    results[k] = LCFResult(FeatureMap(np.ascontiguousarray(fmap), self.stride),
                                           prepared[k][1], prepared[k][2])
        return [r for r in results if r is not None]
