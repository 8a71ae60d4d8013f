"""Convolutional backbones in PyTorch (VGG-16 conv stack, EfficientNet-Lite0) and their weight
loaders; the modules are our own, only weights are read from files.

- VGG-16 from the ONNX initialisers of a Keras export (the packaged file), a torchvision
  ``vgg16-*.pth`` state dict, or a Keras ``vgg16_weights_*_notop.h5`` (needs h5py). Keras weights
  expect caffe preprocessing (BGR, 0-255, minus the BGR means), torchvision's torch preprocessing
  (RGB / 255, ImageNet mean and std); the preprocessing travels with the weights
  (:class:`VGG16Weights`).
- EfficientNet-Lite0 from a state dict in ``efficientnet_lite_pytorch``'s layout, loaded strictly
  (every key, nothing left over) into our rebuild of that architecture, with TensorFlow "SAME"
  padding computed from the input size.

Tensors are NCHW; images are batches of (N, H, W, 3) RGB uint8 arrays.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, get_args

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray
from torch import Tensor, nn

from objchange.components.layers import LITE0_LAYERS, VGG16_CONVS, VGG16_LAYERS

Preprocessing = Literal["caffe", "torch", "lite"]
PREPROCESSINGS: tuple[Preprocessing, ...] = get_args(Preprocessing)

CAFFE_BGR_MEAN = (103.939, 116.779, 123.68)
IMAGENET_RGB_MEAN = (0.485, 0.456, 0.406)
IMAGENET_RGB_STD = (0.229, 0.224, 0.225)
LITE_MEAN, LITE_STD = 127.0, 128.0

# Index of each convolution in torchvision's ``vgg16().features`` (and in ours).
TORCHVISION_CONV_INDICES: tuple[int, ...] = (0, 2, 5, 7, 10, 12, 14, 17, 19, 21, 24, 26, 28)


def preprocess(images: NDArray[np.uint8], preprocessing: Preprocessing) -> Tensor:
    """(N, H, W, 3) RGB uint8 images to an (N, 3, H, W) float32 network input.

    caffe: BGR order, 0-255, minus :data:`CAFFE_BGR_MEAN`. torch: RGB / 255, minus
    :data:`IMAGENET_RGB_MEAN`, divided by :data:`IMAGENET_RGB_STD`. lite: (RGB - 127) / 128.
    """
    if images.dtype != np.uint8 or images.ndim != 4 or images.shape[3] != 3:
        raise ValueError(
            f"images: expected uint8 (N, H, W, 3), got {images.dtype} {images.shape}"
        )
    x = torch.from_numpy(np.ascontiguousarray(images)).permute(0, 3, 1, 2).float()
    if preprocessing == "caffe":
        return x.flip(1) - torch.tensor(CAFFE_BGR_MEAN).view(1, 3, 1, 1)
    if preprocessing == "torch":
        mean = torch.tensor(IMAGENET_RGB_MEAN).view(1, 3, 1, 1)
        std = torch.tensor(IMAGENET_RGB_STD).view(1, 3, 1, 1)
        return (x / 255.0 - mean) / std
    if preprocessing == "lite":
        return (x - LITE_MEAN) / LITE_STD
    raise ValueError(
        f"preprocessing: expected one of {list(PREPROCESSINGS)}, got {preprocessing!r}"
    )


# --------------------------------------------------------------------------------------------
# VGG-16
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class VGG16Weights:
    """The 13 convolutions of VGG-16 in PyTorch layout.

    Attributes:
        kernels: 13 float32 arrays (out, in, 3, 3), in :data:`VGG16_CONVS` order.
        biases: 13 float32 arrays (out,).
        preprocessing: the input normalisation these weights were trained with.
        source: the file they came from.
    """

    kernels: tuple[NDArray[np.float32], ...]
    biases: tuple[NDArray[np.float32], ...]
    preprocessing: Preprocessing
    source: str

    def __post_init__(self) -> None:
        if len(self.kernels) != 13 or len(self.biases) != 13:
            raise ValueError(
                f"{self.source}: expected 13 VGG-16 convolutions, got {len(self.kernels)} "
                f"kernels and {len(self.biases)} biases"
            )
        for (name, cin, cout), k, b in zip(VGG16_CONVS, self.kernels, self.biases, strict=True):
            if k.shape != (cout, cin, 3, 3) or b.shape != (cout,):
                raise ValueError(
                    f"{self.source}: {name}: expected kernel ({cout}, {cin}, 3, 3) and bias "
                    f"({cout},), got {k.shape} and {b.shape}"
                )
        if self.preprocessing not in PREPROCESSINGS:
            raise ValueError(f"preprocessing: expected one of {list(PREPROCESSINGS)}, "
                             f"got {self.preprocessing!r}")

    def torchvision_state_dict(self) -> dict[str, Tensor]:
        """``features.N.weight`` / ``features.N.bias`` tensors, torchvision's key names; they
        share memory with writable C-contiguous float32 arrays, copy others."""
        def tensor(a: NDArray[np.float32]) -> Tensor:
            return torch.from_numpy(np.require(a, np.float32, ("C_CONTIGUOUS", "WRITEABLE")))

        out: dict[str, Tensor] = {}
        for idx, k, b in zip(TORCHVISION_CONV_INDICES, self.kernels, self.biases, strict=True):
            out[f"features.{idx}.weight"] = tensor(k)
            out[f"features.{idx}.bias"] = tensor(b)
        return out


def _keras_block_name(name: str) -> str | None:
    m = re.search(r"block(\d)_conv(\d)", name)
    return None if m is None else f"block{m.group(1)}_conv{m.group(2)}"


def read_vgg16_onnx(path: str | Path, *, preprocessing: Preprocessing = "caffe") -> VGG16Weights:
    """VGG-16 convolutions from an ONNX file's initialisers.

    The graph's Conv nodes are taken in graph (topological) order; there must be at least 13 and
    the first 13 must have VGG-16's shapes, 3 x 3 kernels, stride 1 and padding 1. Where node or
    initialiser names carry Keras layer names (``block3_conv2``...), they must agree with the
    position. ``preprocessing`` defaults to caffe, which is what Keras exports expect.
    """
    import onnx
    from onnx import numpy_helper

    src = str(path)
    try:
        model = onnx.load(src)
    except Exception as exc:  # onnx raises DecodeError, OSError...: report them all as one
        raise ValueError(f"weights: cannot read {src} as an ONNX model ({exc})") from exc
    inits = {t.name: t for t in model.graph.initializer}
    convs = [n for n in model.graph.node if n.op_type == "Conv"]
    if len(convs) < 13:
        raise ValueError(f"{src}: expected the 13 Conv nodes of VGG-16, found {len(convs)}")
    kernels: list[NDArray[np.float32]] = []
    biases: list[NDArray[np.float32]] = []
    for node, (name, _, _) in zip(convs[:13], VGG16_CONVS, strict=True):
        attrs = {a.name: onnx.helper.get_attribute_value(a) for a in node.attribute}
        if (list(attrs.get("strides", [1, 1])) != [1, 1]
                or list(attrs.get("pads", [0, 0, 0, 0])) != [1, 1, 1, 1]
                or int(attrs.get("group", 1)) != 1):
            raise ValueError(f"{src}: Conv node {node.name!r} (expected {name}) is not a 3x3 "
                             f"stride-1 pad-1 convolution: {attrs}")
        found = _keras_block_name(node.name) or _keras_block_name(node.input[1])
        if found is not None and found != name:
            raise ValueError(f"{src}: Conv node {node.name!r} is {found}, expected {name}")
        if len(node.input) < 3 or node.input[1] not in inits or node.input[2] not in inits:
            raise ValueError(f"{src}: Conv node {node.name!r} ({name}) has no weight and bias "
                             f"initialisers")
        kernels.append(numpy_helper.to_array(inits[node.input[1]]).astype(np.float32))
        biases.append(numpy_helper.to_array(inits[node.input[2]]).astype(np.float32))
    return VGG16Weights(tuple(kernels), tuple(biases), preprocessing, src)


def onnx_conv_stack(path: str | Path) -> Any:
    """The ONNX file's own graph from its input to ``block5_pool`` as an ``onnx.ModelProto`` with
    free batch and spatial sizes, input (N, H, W, 3) channels-last (the Keras export's layout),
    output pool5 (N, 512, H / 32, W / 32). For running the original graph with another runtime
    (ONNX Runtime, ``onnx.reference``) as a check or a comparison."""
    import onnx

    model = onnx.load(str(path))
    nodes = list(model.graph.node)
    last = next((i for i, n in enumerate(nodes)
                 if n.op_type == "MaxPool" and "block5_pool" in n.name), None)
    if last is None:
        raise ValueError(f"{path}: expected a MaxPool node named ...block5_pool...")
    used = {name for n in nodes[: last + 1] for name in n.input}
    graph = onnx.helper.make_graph(
        nodes[: last + 1], "vgg16_conv_stack",
        [onnx.helper.make_tensor_value_info(model.graph.input[0].name, onnx.TensorProto.FLOAT,
                                            ["n", "height", "width", 3])],
        [onnx.helper.make_tensor_value_info(nodes[last].output[0], onnx.TensorProto.FLOAT, None)],
        [t for t in model.graph.initializer if t.name in used],
    )
    return onnx.helper.make_model(graph, opset_imports=model.opset_import,
                                  ir_version=model.ir_version)


def read_vgg16_torchvision(path: str | Path) -> VGG16Weights:
    """VGG-16 convolutions from a torchvision ``vgg16-*.pth`` state dict (``features.N.*`` keys;
    the classifier keys are ignored). These weights take torch preprocessing."""
    src = str(path)
    try:
        state = torch.load(src, map_location="cpu", weights_only=True)
    except Exception as exc:  # pickle / zip errors of many kinds
        raise ValueError(f"weights: cannot read {src} as a PyTorch state dict ({exc})") from exc
    if not isinstance(state, Mapping):
        raise ValueError(f"{src}: expected a state dict (mapping), got {type(state).__name__}")
    kernels, biases = [], []
    for idx, (name, _, _) in zip(TORCHVISION_CONV_INDICES, VGG16_CONVS, strict=True):
        wk, bk = f"features.{idx}.weight", f"features.{idx}.bias"
        if wk not in state or bk not in state:
            raise ValueError(f"{src}: expected torchvision keys {wk} and {bk} ({name})")
        kernels.append(state[wk].detach().cpu().numpy().astype(np.float32))
        biases.append(state[bk].detach().cpu().numpy().astype(np.float32))
    return VGG16Weights(tuple(kernels), tuple(biases), "torch", src)


def read_vgg16_keras_h5(path: str | Path) -> VGG16Weights:
    """VGG-16 convolutions from a Keras HDF5 weights file (``vgg16_weights_tf_dim_ordering_tf_
    kernels_notop.h5`` or a whole saved model with a ``model_weights`` group).

    Each layer group ``blockB_convC`` lists its datasets in the ``weight_names`` attribute
    (``blockB_convC_W_1:0``, ``blockB_convC_b_1:0`` in the Keras 2 application files); kernels are
    (3, 3, in, out) and are transposed to (out, in, 3, 3). These weights take caffe preprocessing.
    """
    try:
        import h5py
    except ImportError as exc:
        raise ValueError(
            "weights: reading Keras .h5 files needs the 'h5py' package (objchange's extra "
            "'keras')"
        ) from exc
    src = str(path)
    kernels, biases = [], []
    try:
        fh = h5py.File(src, "r")
    except OSError as exc:
        raise ValueError(f"weights: cannot read {src} as an HDF5 file ({exc})") from exc
    with fh:
        root = fh.get("model_weights", fh)
        for name, cin, cout in VGG16_CONVS:
            if name not in root:
                raise ValueError(f"{src}: expected a Keras layer group {name!r}")
            group = root[name]
            names = [n.decode() if isinstance(n, bytes) else str(n)
                     for n in group.attrs.get("weight_names", [])]
            if len(names) != 2:
                raise ValueError(f"{src}: {name}: expected 2 weight_names (kernel, bias), got "
                                 f"{names}")
            kernel = np.asarray(group[names[0]], dtype=np.float32)
            bias = np.asarray(group[names[1]], dtype=np.float32)
            if kernel.shape != (3, 3, cin, cout):
                raise ValueError(f"{src}: {name}: expected a channels-last kernel "
                                 f"(3, 3, {cin}, {cout}), got {kernel.shape}")
            kernels.append(np.ascontiguousarray(kernel.transpose(3, 2, 0, 1)))
            biases.append(bias)
    return VGG16Weights(tuple(kernels), tuple(biases), "caffe", src)


def read_vgg16_weights(path: str | Path) -> VGG16Weights:
    """VGG-16 weights from ``.onnx``, ``.pth`` / ``.pt`` or ``.h5`` / ``.hdf5`` by extension."""
    suffix = Path(path).suffix.lower()
    if suffix == ".onnx":
        return read_vgg16_onnx(path)
    if suffix in (".pth", ".pt"):
        return read_vgg16_torchvision(path)
    if suffix in (".h5", ".hdf5"):
        return read_vgg16_keras_h5(path)
    raise ValueError(
        f"weights: expected a .onnx, .pth/.pt or .h5/.hdf5 VGG-16 file, got {Path(path).name!r}"
    )


class VGG16Features(nn.Module):
    """VGG-16's convolutional part: 13 3x3 convolutions with ReLU and 5 2x2 max pools.

    ``features`` has torchvision's layout and indices (conv at 0, 2, 5, ...; pool5 at 30), so a
    torchvision state dict's ``features.*`` keys load into it directly. An (N, 3, H, W) input
    gives conv5_3 (N, 512, H/16, W/16) and pool5 (N, 512, H/32, W/32) (floor division).
    """

    def __init__(self, preprocessing: Preprocessing = "caffe") -> None:
        super().__init__()
        layers: list[nn.Module] = []
        for i, (name, cin, cout) in enumerate(VGG16_CONVS):
            layers += [nn.Conv2d(cin, cout, 3, padding=1), nn.ReLU(inplace=True)]
            if i + 1 == len(VGG16_CONVS) or VGG16_CONVS[i + 1][0][:6] != name[:6]:
                layers.append(nn.MaxPool2d(2, 2))  # the end of a block
        self.features = nn.Sequential(*layers)
        self.preprocessing: Preprocessing = preprocessing
        self.layers = VGG16_LAYERS

    def forward(self, x: Tensor, layer: str = "pool5") -> Tensor:
        end, _ = self.layers[layer]
        out: Tensor = self.features[: end + 1](x)
        return out


def build_vgg16(weights: VGG16Weights) -> VGG16Features:
    """An eval-mode :class:`VGG16Features` holding ``weights`` (built on the meta device and
    given the weights' tensors, so no random initialisation runs first)."""
    with torch.device("meta"):
        net = VGG16Features(weights.preprocessing)
    net.load_state_dict(weights.torchvision_state_dict(), strict=True, assign=True)
    return net.eval()


# --------------------------------------------------------------------------------------------
# EfficientNet-Lite0
# --------------------------------------------------------------------------------------------

# (repeats, kernel, stride, expand ratio, input filters, output filters) of Lite0's 7 stages.
LITE0_STAGES: tuple[tuple[int, int, int, int, int, int], ...] = (
    (1, 3, 1, 1, 32, 16), (2, 3, 2, 6, 16, 24), (2, 5, 2, 6, 24, 40), (3, 3, 2, 6, 40, 80),
    (3, 5, 1, 6, 80, 112), (4, 5, 2, 6, 112, 192), (1, 3, 1, 6, 192, 320),
)
LITE0_BN_EPS = 1e-3


class SameConv2d(nn.Conv2d):
    """Conv2d with TensorFlow "SAME" padding: output size ceil(input / stride), the extra pixel
    of an odd total padding on the bottom / right."""

    def forward(self, x: Tensor) -> Tensor:
        ih, iw = x.shape[-2:]
        kh, kw = self.kernel_size
        sh, sw = self.stride
        pad_h = max((-(-ih // sh) - 1) * sh + kh - ih, 0)
        pad_w = max((-(-iw // sw) - 1) * sw + kw - iw, 0)
        if pad_h or pad_w:
            x = F.pad(x, [pad_w // 2, pad_w - pad_w // 2, pad_h // 2, pad_h - pad_h // 2])
        return F.conv2d(x, self.weight, self.bias, self.stride, 0, self.dilation, self.groups)


class MBConvBlock(nn.Module):
    """Mobile inverted bottleneck without squeeze-excitation (Lite): 1x1 expand, depthwise k x k,
    1x1 project, ReLU6, identity skip when the shape is kept."""

    def __init__(self, kernel: int, stride: int, expand: int, cin: int, cout: int) -> None:
        super().__init__()
        mid = cin * expand
        self.expand = expand != 1
        if self.expand:
            self._expand_conv = SameConv2d(cin, mid, 1, bias=False)
            self._bn0 = nn.BatchNorm2d(mid, eps=LITE0_BN_EPS)
        self._depthwise_conv = SameConv2d(mid, mid, kernel, stride=stride, groups=mid, bias=False)
        self._bn1 = nn.BatchNorm2d(mid, eps=LITE0_BN_EPS)
        self._project_conv = SameConv2d(mid, cout, 1, bias=False)
        self._bn2 = nn.BatchNorm2d(cout, eps=LITE0_BN_EPS)
        self.skip = stride == 1 and cin == cout

    def forward(self, x: Tensor) -> Tensor:
        y = F.relu6(self._bn0(self._expand_conv(x))) if self.expand else x
        y = F.relu6(self._bn1(self._depthwise_conv(y)))
        y = self._bn2(self._project_conv(y))
        out: Tensor = y + x if self.skip else y
        return out


class EfficientNetLite0(nn.Module):
    """EfficientNet-Lite0 with ``efficientnet_lite_pytorch``'s parameter names.

    Layers for LCFs: "stage7" (320 channels, the last MBConv stage) and "head" (1280 channels,
    after the 1x1 head convolution); both have stride 32 (exact for sides that are multiples of
    32). :meth:`logits` is the ImageNet classifier (1000 classes).
    """

    def __init__(self, preprocessing: Preprocessing = "lite") -> None:
        super().__init__()
        self._conv_stem = SameConv2d(3, 32, 3, stride=2, bias=False)
        self._bn0 = nn.BatchNorm2d(32, eps=LITE0_BN_EPS)
        blocks: list[nn.Module] = []
        for repeats, kernel, stride, expand, cin, cout in LITE0_STAGES:
            blocks.append(MBConvBlock(kernel, stride, expand, cin, cout))
            blocks += [MBConvBlock(kernel, 1, expand, cout, cout) for _ in range(repeats - 1)]
        self._blocks = nn.ModuleList(blocks)
        self._conv_head = SameConv2d(320, 1280, 1, bias=False)
        self._bn1 = nn.BatchNorm2d(1280, eps=LITE0_BN_EPS)
        self._fc = nn.Linear(1280, 1000)
        self.preprocessing: Preprocessing = preprocessing
        self.layers = LITE0_LAYERS

    def forward(self, x: Tensor, layer: str = "stage7") -> Tensor:
        end, _ = self.layers[layer]
        x = F.relu6(self._bn0(self._conv_stem(x)))
        for block in self._blocks:
            x = block(x)
        if end == len(self._blocks):
            x = F.relu6(self._bn1(self._conv_head(x)))
        return x

    def logits(self, x: Tensor) -> Tensor:
        """(N, 1000) ImageNet logits: head features, global average pool, linear layer."""
        pooled: Tensor = self(x, "head").mean(dim=(2, 3))
        out: Tensor = self._fc(pooled)
        return out


def build_efficientnet_lite0(path: str | Path) -> EfficientNetLite0:
    """An eval-mode :class:`EfficientNetLite0` from an ``efficientnet-lite0-*.pth`` state dict
    (loaded strictly: every key must match)."""
    src = str(path)
    try:
        state = torch.load(src, map_location="cpu", weights_only=True)
    except Exception as exc:  # pickle / zip errors of many kinds
        raise ValueError(f"weights: cannot read {src} as a PyTorch state dict ({exc})") from exc
    net = EfficientNetLite0()
    try:
        net.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        raise ValueError(f"{src}: not an EfficientNet-Lite0 state dict ({exc})") from exc
    return net.eval()
