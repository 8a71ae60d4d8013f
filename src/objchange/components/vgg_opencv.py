"""VGG-16's conv stack through OpenCV DNN, without PyTorch: the LCF extractor's "opencv" engine.

The stack (13 3 x 3 convolutions with ReLU, 2 x 2 max pools) to ``conv5_3`` or ``pool5`` is
written as an ONNX graph from the weights (:func:`vgg16_onnx`: input (N, 3, H, W) float32,
already preprocessed, any H and W; output (N, 512, H / 16, W / 16) or (N, 512, H / 32, W / 32))
and kept in the user's cache beside the weights
(``$XDG_CACHE_HOME/objchange/weights/vgg16-<sha256>-<layer>.onnx``, written atomically), so a
later run reads it with OpenCV alone: neither ``torch`` nor ``onnx`` is imported.
:func:`preprocess_numpy` and :func:`l2_normalise_numpy` are numpy twins of
:func:`objchange.components.backbone.preprocess` and
:func:`objchange.components.lcf.l2_normalise_cells`.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from objchange.components.layers import VGG16_LAYERS

#: VGG-16's ImageNet preprocessing constants (the same values as in ``backbone``, which imports
#: PyTorch).
CAFFE_BGR_MEAN = np.array([103.939, 116.779, 123.68], np.float32)
IMAGENET_RGB_MEAN = np.array([0.485, 0.456, 0.406], np.float32)
IMAGENET_RGB_STD = np.array([0.229, 0.224, 0.225], np.float32)
#: Indices (in torchvision's ``features``) of the convolutions after which a block's pool comes.
POOLED_AFTER = (1, 3, 6, 9, 12)


def preprocess_numpy(images: NDArray[np.uint8], preprocessing: str) -> NDArray[np.float32]:
    """(N, H, W, 3) RGB uint8 images to an (N, 3, H, W) float32 input ("caffe" or "torch")."""
    if images.dtype != np.uint8 or images.ndim != 4 or images.shape[3] != 3:
        raise ValueError(f"images: expected uint8 (N, H, W, 3), got {images.dtype} "
                         f"{images.shape}")
    x = images.transpose(0, 3, 1, 2).astype(np.float32)
    if preprocessing == "caffe":
        out = x[:, ::-1] - CAFFE_BGR_MEAN.reshape(1, 3, 1, 1)
    elif preprocessing == "torch":
        out = (x / np.float32(255.0) - IMAGENET_RGB_MEAN.reshape(1, 3, 1, 1)) / (
            IMAGENET_RGB_STD.reshape(1, 3, 1, 1))
    else:
        raise ValueError(f"preprocessing: expected 'caffe' or 'torch', got {preprocessing!r}")
    return np.ascontiguousarray(out, dtype=np.float32)


def l2_normalise_numpy(maps: NDArray[np.float32]) -> NDArray[np.float32]:
    """(N, C, h, w) maps with every (N, :, i, j) vector divided by its L2 norm (zeros stay 0)."""
    norms = np.sqrt(np.einsum("nchw,nchw->nhw", maps, maps))[:, None]
    out: NDArray[np.float32] = maps / np.maximum(norms, np.finfo(np.float32).tiny)
    return out.astype(np.float32, copy=False)


def vgg16_onnx(kernels: tuple[NDArray[np.float32], ...], biases: tuple[NDArray[np.float32], ...],
               layer: str) -> bytes:
    """The serialised ONNX graph of the stack up to ``layer`` ("conv5_3" or "pool5")."""
    from onnx import TensorProto, helper, numpy_helper

    if layer not in VGG16_LAYERS:
        raise ValueError(f"layer: expected one of {sorted(VGG16_LAYERS)}, got {layer!r}")
    nodes, inits, x = [], [], "input"
    for i, (k, b) in enumerate(zip(kernels, biases, strict=True)):
        inits += [numpy_helper.from_array(np.asarray(k, np.float32), f"w{i}"),
                  numpy_helper.from_array(np.asarray(b, np.float32), f"b{i}")]
        nodes += [helper.make_node("Conv", [x, f"w{i}", f"b{i}"], [f"c{i}"], pads=[1, 1, 1, 1],
                                   kernel_shape=[3, 3]),
                  helper.make_node("Relu", [f"c{i}"], [f"r{i}"])]
        x = f"r{i}"
        if i in POOLED_AFTER and (i < 12 or layer == "pool5"):
            nodes.append(helper.make_node("MaxPool", [x], [f"p{i}"], kernel_shape=[2, 2],
                                          strides=[2, 2]))
            x = f"p{i}"
    graph = helper.make_graph(
        nodes, f"vgg16_{layer}",
        [helper.make_tensor_value_info("input", TensorProto.FLOAT, ["n", 3, "h", "w"])],
        [helper.make_tensor_value_info(x, TensorProto.FLOAT, ["n", 512, "oh", "ow"])], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    return bytes(model.SerializeToString())


def load_stack(weights_path: str | Path, layer: str) -> tuple[OpenCVStack, str]:
    """The weights file's stack to ``layer`` on OpenCV DNN and the weights' preprocessing, from
    the cached graph (``vgg16-<sha256>-<layer>-<preprocessing>.onnx``) where one reads, else
    built from the weights (:func:`~objchange.components.weights_cache.cached_vgg16_weights`)
    and cached; a cache that cannot be written only costs time."""
    from objchange.components.weights_cache import cache_folder
    from objchange.io.weights import sha256_of

    folder, stem = cache_folder(), f"vgg16-{sha256_of(weights_path)}-{layer}-"
    for known in sorted(folder.glob(f"{stem}*.onnx")) if folder.is_dir() else ():
        with contextlib.suppress(ValueError):
            return OpenCVStack(known), known.stem[len(stem):]
    from objchange.components.weights_cache import cached_vgg16_weights
    from objchange.io.atomic import write_bytes

    weights = cached_vgg16_weights(weights_path)
    model = vgg16_onnx(weights.kernels, weights.biases, layer)
    with contextlib.suppress(OSError):
        write_bytes(folder / f"{stem}{weights.preprocessing}.onnx", model)
    return OpenCVStack(model), weights.preprocessing


class OpenCVStack:
    """The stack on OpenCV DNN (CPU, fp32): (N, 3, H, W) preprocessed inputs to raw maps.

    Args:
        model: an ONNX file of :func:`vgg16_onnx`'s graph, or its bytes.
    """

    def __init__(self, model: Path | bytes) -> None:
        import cv2

        try:
            self.net: Any = (cv2.dnn.readNetFromONNX(str(model)) if isinstance(model, Path)
                             else cv2.dnn.readNetFromONNX(np.frombuffer(model, np.uint8)))
        except cv2.error as exc:
            raise ValueError(f"model: OpenCV cannot read the VGG-16 graph ({exc})") from exc

    def __call__(self, x: NDArray[np.float32]) -> NDArray[np.float32]:
        self.net.setInput(np.ascontiguousarray(x, np.float32))
        return np.asarray(self.net.forward(), np.float32)
