"""Local convolutional features (LCFs): working image -> L2-normalised conv feature map.

Images reach the backbone at their working size (:func:`objchange.core.prepare.prepare_image`:
sides multiples of 32). VGG-16's pool5 of a 1024 x 768 working image is a 512 x 24 x 32 map with
stride 32; conv5_3 has stride 16. Each cell vector is divided by its L2 norm (a zero vector stays
zero). The map is in working-image pixels. The ``lcf`` component (:class:`LCFComponent`) is one
image's map, computed once and kept by :mod:`objchange.components.cache`; the ``lcf_fine``
component (:class:`FineLCFComponent`) is the same backbone's finer map (VGG-16's conv5_3).

Precision "auto" picks bf16 on CPUs with AVX512-BF16 or AMX and on CUDA devices that support it,
else fp32 (bf16 cells keep a cosine above 0.999 with fp32). Engines (:func:`cpu_engine`): on a
CPU without AMX, VGG-16 in fp32 runs through OpenCV DNN (:mod:`objchange.components.vgg_opencv`;
no PyTorch import); elsewhere on the CPU through pre-packed oneDNN convolutions
(:mod:`objchange.components.packed`) with its first two blocks on cache-sized row strips
(:mod:`objchange.components.strips`; the same values as one pass); on CUDA, and for
EfficientNet-Lite0, the eager module under autocast. Speed of each: benchmarks/README.md.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from objchange.components.base import register_component
from objchange.components.config import ComponentConfig
from objchange.components.hardware import Device, Precision, resolve_device, resolve_precision
from objchange.components.layers import BACKBONE_LAYERS
from objchange.components.lcf_options import (
    BACKBONES,
    DEFAULT_LAYERS,
    FINE_LAYERS,
    BackboneName,
)
from objchange.core.integral import FeatureMap
from objchange.core.prepare import PreparedImage

if TYPE_CHECKING:
    import torch

    from objchange.components import backbone as bb
    from objchange.components.vgg_opencv import OpenCVStack
    from objchange.io.weights import ResolvedFile

Engine = Literal["packed", "eager", "opencv"]


#: Images per forward pass on CUDA by default (on the CPU one image at a time is fastest).
CUDA_BATCH = 16

#: Output rows per strip of VGG-16's first two blocks (:func:`striped`); 32 rows of pool2 are
#: 128 input rows (``benchmarks/bench_lcf.py``: 24 - 48 were within noise of each other).
STRIP_ROWS = 32


def cpu_engine(backbone: str, device: str, precision: str) -> Engine:
    """The engine "auto" picks: for VGG-16 in fp32 on a CPU without AMX (whose flags can be
    read) "opencv", the faster one there (``benchmarks/README.md``, "Any CPU"); for VGG-16 on
    other CPUs "packed"; else "eager"."""
    from objchange.components.hardware import cpu_flags

    if backbone != "vgg16" or device != "cpu":
        return "eager"
    flags = cpu_flags()
    if precision == "fp32" and flags is not None and "amx_tile" not in flags:
        return "opencv"
    return "packed"


def striped(stack: torch.nn.Sequential) -> torch.nn.Sequential:
    """A packed VGG-16 stack (:func:`objchange.components.packed.pack_sequential`) with its max
    pools as :class:`~objchange.components.strips.MaxPool2x2` and its first two blocks run on row
    strips (:class:`~objchange.components.strips.RowStrips`): the same values, the early,
    memory-bound layers' activations kept in the cache."""
    import torch

    from objchange.components.strips import MaxPool2x2, RowStrips

    layers = [MaxPool2x2() if isinstance(m, torch.nn.MaxPool2d) else m for m in stack]
    pools = [k for k, m in enumerate(layers) if isinstance(m, MaxPool2x2)]
    if len(pools) < 2:
        return torch.nn.Sequential(*layers)
    return torch.nn.Sequential(RowStrips(layers[: pools[1] + 1], rows=STRIP_ROWS),
                               *layers[pools[1] + 1:])


def l2_normalise_cells(maps: torch.Tensor) -> torch.Tensor:
    """(N, C, h, w) maps with every (N, :, i, j) vector divided by its L2 norm (zeros stay 0)."""
    import torch

    norms = torch.linalg.vector_norm(maps, dim=1, keepdim=True)
    return maps / torch.clamp(norms, min=torch.finfo(maps.dtype).tiny)


class LCFExtractor:
    """A backbone that turns working images into L2-normalised feature maps.

    Every option is checked and resolved (weights file, device, precision, engine) when it is
    made; the network itself loads on first use, so :attr:`engine` and the other settings can be
    read, e.g. for a store fingerprint, without loading (or importing) PyTorch.

    Args:
        backbone: "vgg16" (default) or "efficientnet-lite0".
        layer: VGG-16 "pool5" (default, stride 32) or "conv5_3" (stride 16); Lite0 "stage7"
            (default, 320 channels) or "head" (1280 channels), both stride 32.
        weights: a weights file; default ``$OBJCHANGE_<MODEL>_WEIGHTS`` or the packaged file
            (:mod:`objchange.io.weights`). VGG-16 accepts .onnx (Keras export), torchvision .pth and
            Keras .h5; the preprocessing follows the file's format.
        device: "auto" (CUDA if available), "cpu" or "cuda".
        precision: "auto", "fp32" or "bf16" (autocast); see the module docstring.
        engine: "auto" (:func:`cpu_engine`), or "torch" (PyTorch: "packed" for VGG-16 on the
            CPU, else "eager") or "opencv" (VGG-16 in fp32 on the CPU through OpenCV DNN,
            :mod:`objchange.components.vgg_opencv`).
        batch_size: images per forward pass in :meth:`feature_maps`; default 1 on the CPU (the
            fastest per image there), :data:`CUDA_BATCH` on CUDA.

    Raises:
        ValueError: an unknown or inconsistent option, named in the message (e.g. ``engine``
            "opencv" with bf16); the :mod:`objchange.io.weights` errors for a missing or corrupt
            weights file.

    Example::

        (fmap,) = LCFExtractor().feature_maps([working_image])  # (768, 1024, 3) uint8 RGB
        fmap.data.shape, fmap.stride                            # (512, 24, 32), 32
    """

    def __init__(
        self,
        *,
        backbone: BackboneName = "vgg16",
        layer: str | None = None,
        weights: str | Path | None = None,
        device: Device = "auto",
        precision: Precision = "auto",
        batch_size: int | None = None,
        engine: Literal["auto", "torch", "opencv"] = "auto",
    ) -> None:
        from objchange.io.weights import resolve

        if backbone not in BACKBONES:
            raise ValueError(f"backbone: expected one of {list(BACKBONES)}, got {backbone!r}")
        if batch_size is not None and (int(batch_size) != batch_size or batch_size < 1):
            raise ValueError(f"batch_size: expected a positive integer, got {batch_size!r}")
        self.backbone: BackboneName = backbone
        self.layer = DEFAULT_LAYERS[backbone] if layer is None else layer
        layers = BACKBONE_LAYERS[backbone]
        if self.layer not in layers:
            raise ValueError(f"layer: expected one of {sorted(layers)} for {backbone}, "
                             f"got {self.layer!r}")
        self.stride = float(layers[self.layer][1])
        self.weights: ResolvedFile = resolve(backbone, "weights", path=weights)
        self.device = resolve_device(device)
        self.precision = resolve_precision(precision, self.device)
        self.batch_size = (int(batch_size) if batch_size is not None
                           else CUDA_BATCH if self.device == "cuda" else 1)
        if engine not in ("auto", "torch", "opencv"):
            raise ValueError(f"engine: expected 'auto', 'torch' or 'opencv', got {engine!r}")
        torch_engine: Engine = ("packed" if backbone == "vgg16" and self.device == "cpu"
                                else "eager")
        if engine == "opencv" and (backbone, self.device, self.precision) != (
                "vgg16", "cpu", "fp32"):
            raise ValueError(f"engine: 'opencv' runs VGG-16 in fp32 on the CPU, got {backbone} "
                             f"in {self.precision} on {self.device}")
        #: How the network runs: "packed" (VGG-16 on the CPU: pre-packed oneDNN convolutions),
        #: "opencv" (VGG-16 through OpenCV DNN) or "eager"; they round differently, so the
        #: store keeps their maps apart.
        self.engine: Engine = (cpu_engine(backbone, self.device, self.precision)
                               if engine == "auto" else "opencv" if engine == "opencv"
                               else torch_engine)
        self._net: bb.VGG16Features | bb.EfficientNetLite0 | None = None
        self._packed: torch.nn.Sequential | None = None
        self._stack: tuple[OpenCVStack, str] | None = None

    @property
    def net(self) -> bb.VGG16Features | bb.EfficientNetLite0:
        """The loaded network (loaded, and for the packed engine packed, on first use)."""
        if self._net is None:
            self._net = self._load()
        return self._net

    def _load(self) -> bb.VGG16Features | bb.EfficientNetLite0:
        import torch

        from objchange.components import backbone as bb
        from objchange.components.packed import can_pack, pack_sequential
        from objchange.components.weights_cache import cached_vgg16_weights

        net: bb.VGG16Features | bb.EfficientNetLite0
        if self.backbone == "vgg16":
            net = bb.build_vgg16(cached_vgg16_weights(self.weights.path))
        else:
            net = bb.build_efficientnet_lite0(self.weights.path)
        if self.engine != "packed":
            net.to(self.device)
            net.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        elif isinstance(net, bb.VGG16Features):
            if not can_pack():
                raise RuntimeError("this PyTorch build lacks oneDNN's packed convolutions "
                                   "(torch.ops.mkldnn), which objchange runs VGG-16 on the CPU "
                                   "with; install an official PyTorch wheel")
            end, _ = net.layers[self.layer]
            dtype = torch.bfloat16 if self.precision == "bf16" else torch.float32
            self._packed = striped(pack_sequential(
                torch.nn.Sequential(*list(net.features)[: end + 1]), dtype=dtype))
        return net

    def _opencv_stack(self) -> tuple[OpenCVStack, str]:
        """The opencv engine's stack and the weights' preprocessing (loaded on first use)."""
        if self._stack is None:
            from objchange.components.vgg_opencv import load_stack

            self._stack = load_stack(self.weights.path, self.layer)
        return self._stack

    @property
    def preprocessing(self) -> str:
        """The input normalisation of the loaded weights ("caffe", "torch" or "lite")."""
        if self.engine == "opencv":
            return self._opencv_stack()[1]
        return str(self.net.preprocessing)

    def run_batch(self, images: NDArray[np.uint8], *, normalise: bool = True
                  ) -> NDArray[np.float32]:
        """(N, H, W, 3) RGB uint8 images of one size, already at the working size, to
        (N, C, H / stride, W / stride) float32 L2-normalised maps (``normalise`` False: the
        layer's raw values)."""
        if self.engine == "opencv":
            from objchange.components.vgg_opencv import l2_normalise_numpy, preprocess_numpy

            stack, preprocessing = self._opencv_stack()
            raw = stack(preprocess_numpy(images, preprocessing))
            return l2_normalise_numpy(raw) if normalise else raw
        import torch

        from objchange.components.backbone import preprocess

        net = self.net
        x = preprocess(images, net.preprocessing).to(self.device)
        if self._packed is not None and self.precision == "bf16":
            x = x.to(torch.bfloat16)
        x = x.contiguous(memory_format=torch.channels_last)
        with torch.inference_mode():
            if self._packed is not None:
                out = self._packed(x)
            else:
                with torch.autocast(self.device, dtype=torch.bfloat16,
                                    enabled=self.precision == "bf16"):
                    out = net(x, self.layer)
        maps = (l2_normalise_cells(out.float()) if normalise else out.float()).contiguous()
        return maps.cpu().numpy().astype(np.float32, copy=False)

    def feature_maps(self, images: Sequence[NDArray[np.uint8]], *, normalise: bool = True
                     ) -> list[FeatureMap]:
        """The maps of (H, W, 3) RGB uint8 working images (sides multiples of 32), in order
        (``normalise`` False: raw); images of the same size share forward passes of up to
        ``batch_size``."""
        results: list[FeatureMap | None] = [None] * len(images)
        by_size: dict[tuple[int, ...], list[int]] = {}
        for k, image in enumerate(images):
            by_size.setdefault(tuple(image.shape), []).append(k)
        for idxs in by_size.values():
            for start in range(0, len(idxs), self.batch_size):
                chunk = idxs[start:start + self.batch_size]
                maps = self.run_batch(np.stack([images[k] for k in chunk]),
                                      normalise=normalise)
                for k, fmap in zip(chunk, maps, strict=True):
                    results[k] = FeatureMap(np.ascontiguousarray(fmap), self.stride)
        return [r for r in results if r is not None]


#: Layers that are a finer layer's 2 x 2 max-pool: where ``lcf`` reads the first and
#: ``lcf_fine`` the second, one forward pass to the finer layer gives both maps (the same values
#: as two passes: a max-pool is exact).
POOLED_FROM: dict[tuple[str, str], str] = {("vgg16", "pool5"): "conv5_3"}
#: Maps made beside the one asked for, kept until the other component asks (at most
#: :data:`OTHER_KEPT`, the oldest dropped first).
_OTHER: dict[tuple[str, str, str], FeatureMap] = {}
OTHER_KEPT = 8


def max_pool_2x2(maps: NDArray[np.float32]) -> NDArray[np.float32]:
    """(N, C, 2h, 2w) -> (N, C, h, w): the maximum of each 2 x 2 block."""
    n, c, h, w = maps.shape
    out: NDArray[np.float32] = maps.reshape(n, c, h // 2, 2, w // 2, 2).max(axis=(3, 5))
    return out


@register_component("lcf")
class LCFComponent:
    """The ``lcf`` component: an image's L2-normalised map (backbone and layer from the config).
    The backbone loads on first use; where :data:`POOLED_FROM` pairs this map with
    ``lcf_fine``'s, or both read one layer, both come from one pass and the other waits for its
    component."""

    name = "lcf"
    stage = "lcf"
    #: The component of the other map of a shared pass.
    other = "lcf_fine"

    def __init__(self, config: ComponentConfig) -> None:
        self.config = config
        self._extractor: LCFExtractor | None = None
        self._finer: LCFExtractor | None = None

    def layer(self) -> str | None:
        """The layer to read (None: the backbone's default)."""
        return self.config.lcf.layer

    def _make(self, layer: str | None) -> LCFExtractor:
        lcf = self.config.lcf
        return LCFExtractor(backbone=lcf.backbone, layer=layer, weights=lcf.weights,
                            device=self.config.device, precision=lcf.precision)

    @property
    def extractor(self) -> LCFExtractor:
        if self._extractor is None:
            self._extractor = self._make(self.layer())
        return self._extractor

    def _coarse_layer(self) -> str:
        """The layer ``lcf`` reads (the configured one, else the backbone's default)."""
        lcf = self.config.lcf
        return lcf.layer or DEFAULT_LAYERS[lcf.backbone]

    def shared_pass(self) -> str | None:
        """The finer layer one pass of which gives both ``lcf`` and ``lcf_fine`` (None: they
        are computed apart)."""
        backbone = self.config.lcf.backbone
        finer = POOLED_FROM.get((backbone, self._coarse_layer()))
        return finer if finer == FINE_LAYERS[backbone] else None

    def fingerprint(self) -> dict[str, Any]:
        """What determines the maps; read without loading the network."""
        from objchange.io.weights import sha256_of

        ex = self.extractor
        return {"backbone": ex.backbone, "layer": ex.layer, "weights": sha256_of(ex.weights.path),
                "precision": ex.precision, "engine": ex.engine}

    def _key(self, name: str, image: PreparedImage) -> tuple[str, str, str]:
        """Names the map of component ``name`` of ``image`` under this configuration."""
        return (name, repr((self.config.lcf, self.config.device)), image.key)

    def compute(self, image: PreparedImage) -> FeatureMap:
        return self.compute_many([image])[0]

    def same_map(self) -> bool:
        """Whether ``lcf`` and ``lcf_fine`` read the same layer (a backbone without a finer one:
        one map serves both)."""
        return self._coarse_layer() == FINE_LAYERS[self.config.lcf.backbone]

    def _both(self, images: Sequence[PreparedImage], finer: str | None
              ) -> list[tuple[FeatureMap, FeatureMap]]:
        """(``lcf``'s map, ``lcf_fine``'s map) of each image, from one pass."""
        if not images:
            return []
        if finer is None:
            return [(m, m) for m in self.extractor.feature_maps([i.working for i in images])]
        from objchange.components.vgg_opencv import l2_normalise_numpy

        if self._finer is None:
            self._finer = self._make(finer)
        raw = self._finer.feature_maps([image.working for image in images], normalise=False)
        return [(FeatureMap(l2_normalise_numpy(max_pool_2x2(m.data[None]))[0], 2 * m.stride),
                 FeatureMap(l2_normalise_numpy(m.data[None])[0], m.stride)) for m in raw]

    def compute_many(self, images: Sequence[PreparedImage]) -> list[FeatureMap]:
        finer = self.shared_pass()
        if finer is None and not self.same_map():
            return self.extractor.feature_maps([image.working for image in images])
        out = [_OTHER.pop(self._key(self.name, image), None) for image in images]
        todo = [k for k, value in enumerate(out) if value is None]
        for k, (coarse, fine) in zip(todo, self._both([images[k] for k in todo], finer),
                                     strict=True):
            mine, theirs = (fine, coarse) if self.name == "lcf_fine" else (coarse, fine)
            out[k] = mine
            while len(_OTHER) >= OTHER_KEPT:
                del _OTHER[next(iter(_OTHER))]
            _OTHER[self._key(self.other, images[k])] = theirs
        return [value for value in out if value is not None]

    def to_arrays(self, value: FeatureMap) -> dict[str, NDArray[Any]]:
        return {"data": value.data, "stride": np.array(value.stride)}

    def from_arrays(self, arrays: dict[str, NDArray[Any]]) -> FeatureMap:
        return FeatureMap(arrays["data"].astype(np.float32), float(arrays["stride"]))


@register_component("lcf_fine")
class FineLCFComponent(LCFComponent):
    """The ``lcf_fine`` component: the configured backbone's finer L2-normalised map
    (:data:`~objchange.components.lcf_options.FINE_LAYERS`: VGG-16's conv5_3, stride 16), what
    ``aligned`` compares cell by cell at the aligned place."""

    name = "lcf_fine"
    other = "lcf"

    def layer(self) -> str | None:
        return FINE_LAYERS[self.config.lcf.backbone]
