"""Darknet YOLO networks (.cfg + .weights) in PyTorch, batched, on the CPU or CUDA: our own reader
of the darknet formats, giving what OpenCV DNN's darknet importer gives.

Sections: ``[convolutional]``, ``[maxpool]``, ``[route]``, ``[shortcut]``, ``[upsample]``,
``[reorg]``, ``[dropout]``, ``[yolo]`` and ``[region]`` with the options of the yolov2, yolov3,
yolov3-tiny, yolov4 and yolov4-tiny cfgs; anything else raises ValueError naming the section.
Batch normalisation is folded into the kernels (eps 1e-6, as OpenCV does).

Output of every [yolo] / [region] layer, for an (N, 3, H, W) RGB input in [0, 1]: (N, R, 5 + K)
float32 rows ``[cx, cy, w, h, objectness, obj * p_1 .. obj * p_K]`` with R = rows * cols *
anchors in (row, col, anchor) order, centre and size as fractions of the network input and class
scores at or below the layer's ``thresh`` set to 0: OpenCV's layout and values. Precision: fp32,
bf16 (CPU) or fp16 (CUDA); channels-last.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, get_args

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray
from torch import Tensor, nn

DarknetPrecision = Literal["fp32", "bf16", "fp16"]
DARKNET_PRECISIONS: tuple[DarknetPrecision, ...] = get_args(DarknetPrecision)
ACTIVATIONS = ("linear", "leaky", "mish", "swish", "logistic")
BN_EPS = 1e-6
REGION_NMS = 0.4
SUPPORTED = ("convolutional", "maxpool", "route", "shortcut", "upsample", "reorg", "dropout",
             "yolo", "region")


@dataclass(frozen=True)
class Section:
    """One ``[kind]`` section of a darknet cfg: its options (name -> raw value) and line."""

    kind: str
    options: Mapping[str, str]
    line: int

    def get(self, name: str, default: float) -> float:
        """A numeric option (ValueError naming the section when it is not a number)."""
        raw = self.options.get(name)
        if raw is None:
            return default
        try:
            return float(raw)
        except ValueError as exc:
            raise ValueError(f"cfg line {self.line} [{self.kind}]: {name}: expected a number, "
                             f"got {raw!r}") from exc

    def integer(self, name: str, default: int) -> int:
        value = self.get(name, default)
        if value != int(value):
            raise ValueError(f"cfg line {self.line} [{self.kind}]: {name}: expected an integer, "
                             f"got {self.options[name]!r}")
        return int(value)

    def numbers(self, name: str) -> list[float]:
        """A comma-separated list option ([] when absent)."""
        raw = self.options.get(name, "")
        try:
            return [float(v) for v in raw.split(",") if v.strip()]
        except ValueError as exc:
            raise ValueError(f"cfg line {self.line} [{self.kind}]: {name}: expected numbers "
                             f"separated by commas, got {raw!r}") from exc


def parse_cfg(text: str) -> tuple[Section, list[Section]]:
    """The ``[net]`` section and the layer sections of a darknet cfg's text, in order."""
    sections: list[Section] = []
    current: dict[str, str] | None = None
    for number, raw in enumerate(text.splitlines(), start=1):
        line = re.split(r"[#;]", raw, maxsplit=1)[0].strip()
        if not line:
            continue
        if line.startswith("["):
            if not line.endswith("]"):
                raise ValueError(f"cfg line {number}: expected a section header [name], "
                                 f"got {raw.strip()!r}")
            current = {}
            sections.append(Section(line[1:-1].strip().lower(), current, number))
        elif "=" in line and current is not None:
            key, value = line.split("=", 1)
            current[key.strip()] = value.strip()
        else:
            raise ValueError(f"cfg line {number}: expected name=value inside a section, "
                             f"got {raw.strip()!r}")
    if not sections or sections[0].kind not in ("net", "network"):
        raise ValueError("cfg: expected a first section [net]")
    return sections[0], sections[1:]


def read_weights_file(path: str | Path) -> NDArray[np.float32]:
    """The float32 parameters of a darknet ``.weights`` file: after the header (int32 major,
    minor, revision; the images seen as uint64 when major * 10 + minor >= 2, else uint32), per
    convolution its biases, with batch_normalize also scales, rolling means and variances, then
    the kernel (out, in / groups, k, k). ValueError for a short or transposed file."""
    p = Path(path)
    data = p.read_bytes()
    if len(data) < 16:
        raise ValueError(f"weights: {p} is too short for a darknet weights file "
                         f"({len(data)} bytes)")
    major, minor, _ = np.frombuffer(data[:12], np.int32)
    start = 20 if major * 10 + minor >= 2 else 16
    if major > 1000 or minor > 1000:
        raise ValueError(f"weights: {p} has transposed weights (version {major}.{minor}), "
                         f"which are not supported")
    if (len(data) - start) % 4:
        raise ValueError(f"weights: {p}: expected float32 parameters after the header, got "
                         f"{len(data) - start} bytes")
    return np.frombuffer(data, np.float32, offset=start)


def _activation(name: str, where: str) -> nn.Module:
    if name == "linear":
        return nn.Identity()
    if name == "leaky":
        return nn.LeakyReLU(0.1, inplace=True)
    if name == "mish":
        return nn.Mish(inplace=True)
    if name == "swish":
        return nn.SiLU(inplace=True)
    if name == "logistic":
        return nn.Sigmoid()
    raise ValueError(f"{where}: activation: expected one of {list(ACTIVATIONS)}, got {name!r}")


class DarknetMaxPool(nn.Module):
    """Darknet max pooling: padding ``size - 1`` (or ``padding=``) split floor left / ceil right
    with -inf, then a ``size`` window every ``stride`` pixels."""

    def __init__(self, size: int, stride: int, padding: int) -> None:
        super().__init__()
        self.size, self.stride = size, stride
        self.pad = [padding // 2, padding - padding // 2, padding // 2, padding - padding // 2]

    def forward(self, x: Tensor) -> Tensor:
        left, right = self.pad[0], self.pad[1]
        h, w = int(x.shape[2]), int(x.shape[3])
        # Windows that reach the padding also hold the edge pixel (padding < size), so edge
        # replication gives the -inf padding's maxima; padding no window reaches is skipped.
        reach_w = ((w + left + right - self.size) // self.stride) * self.stride + self.size
        reach_h = ((h + left + right - self.size) // self.stride) * self.stride + self.size
        pad = [left, max(0, reach_w - w - left), left, max(0, reach_h - h - left)]
        if any(pad):
            x = F.pad(x, pad, mode="replicate")
        return F.max_pool2d(x, self.size, self.stride)


def reorg(x: Tensor, stride: int) -> Tensor:
    """Darknet's (and OpenCV's) [reorg]: the (N, C, H, W) buffer read as (N, C / s^2, H s, W s),
    each s x s block moved to channels (offset-major), the result read as (N, C s^2, H / s,
    W / s)."""
    n, c, h, w = x.shape
    s = stride
    if c % (s * s) or h % s or w % s:
        raise ValueError(f"reorg: expected channels divisible by {s * s} and sides by {s}, "
                         f"got {tuple(x.shape)}")
    y = x.contiguous().reshape(n, c // (s * s), h, s, w, s)
    y = y.permute(0, 3, 5, 1, 2, 4).reshape(n, c, h, w)
    return y.reshape(n, c * s * s, h // s, w // s)


@dataclass(frozen=True)
class OutputSpec:
    """How one [yolo] / [region] layer turns its input into rows.

    Attributes:
        anchors: (A, 2) anchor (w, h), in network-input pixels (yolo) or grid cells (region).
        classes: K.
        softmax: region (v2) softmax over classes; else independent logistics (yolo).
        scale_x_y: yolo v4's centre scaling (1 for none).
        in_cells: anchors are in grid cells (region) rather than input pixels (yolo).
        thresh: class scores at or below it are set to 0.
        classfix: region ``classfix``; -1 zeroes the class scores of objectness < 0.5.
        nms: OpenCV's NMS inside the layer (0: none): per class, among rows scoring above
            ``thresh``, a row overlapping a better one by IoU > ``nms`` gets that class's score
            0. yolo layers take ``nms_threshold`` (default 0); region layers always 0.4.
    """

    anchors: tuple[tuple[float, float], ...]
    classes: int
    softmax: bool
    scale_x_y: float
    in_cells: bool
    thresh: float
    classfix: int = 0
    nms: float = 0.0

    def rows(self, x: Tensor, net_size: tuple[int, int]) -> Tensor:
        """(N, A (5 + K), h, w) raw predictions to (N, h w A, 5 + K) float32 rows."""
        n, _, rows, cols = x.shape
        a, cell = len(self.anchors), 5 + self.classes
        if x.shape[1] != a * cell:
            raise ValueError(f"yolo/region layer: expected {a} x (5 + {self.classes}) = "
                             f"{a * cell} input channels, got {x.shape[1]}")
        p = x.float().reshape(n, a, cell, rows, cols).permute(0, 3, 4, 1, 2)  # (N, h, w, A, c)
        gy = torch.arange(rows, device=x.device, dtype=torch.float32).view(1, rows, 1, 1)
        gx = torch.arange(cols, device=x.device, dtype=torch.float32).view(1, 1, cols, 1)
        anchors = torch.tensor(self.anchors, device=x.device, dtype=torch.float32)
        norm_w, norm_h = (cols, rows) if self.in_cells else net_size
        s = self.scale_x_y
        cx = (gx + (torch.sigmoid(p[..., 0]) - 0.5) * s + 0.5) / cols
        cy = (gy + (torch.sigmoid(p[..., 1]) - 0.5) * s + 0.5) / rows
        w = torch.exp(p[..., 2]) * anchors[:, 0] / norm_w
        h = torch.exp(p[..., 3]) * anchors[:, 1] / norm_h
        obj = torch.sigmoid(p[..., 4])
        cls = torch.softmax(p[..., 5:], dim=-1) if self.softmax else torch.sigmoid(p[..., 5:])
        scale = torch.where(obj < 0.5, 0.0, obj) if self.classfix == -1 else obj
        prob = cls * scale.unsqueeze(-1)
        prob = torch.where(prob > self.thresh, prob, 0.0)
        out = torch.cat([torch.stack([cx, cy, w, h, obj], dim=-1), prob], dim=-1)
        return out.reshape(n, rows * cols * a, cell)


@dataclass
class _Layer:
    kind: str
    module: nn.Module | None = None
    inputs: tuple[int, ...] = ()
    groups: int = 1
    group_id: int = 0
    alpha: float = 1.0
    output: OutputSpec | None = None
    channels: int = 0
    conv: int = -1
    extra: dict[str, int] = field(default_factory=dict)


class DarknetNet(nn.Module):
    """A darknet network built from a cfg's sections and its weights.

    Args:
        cfg_text: the cfg's text.
        weights: the ``.weights`` file's float32 parameters (:func:`read_weights_file`).
        name: how errors name the files.
    """

    def __init__(self, cfg_text: str, weights: NDArray[np.float32], *, name: str = "cfg") -> None:
        super().__init__()
        net, sections = parse_cfg(cfg_text)
        channels = int(net.get("channels", 3))
        if channels != 3:
            raise ValueError(f"{name}: [net] channels: expected 3 (RGB), got {channels}")
        self.layers: list[_Layer] = []
        self.convs = nn.ModuleList()
        out_channels: list[int] = []
        offset = 0
        for i, sec in enumerate(sections):
            where = f"{name} line {sec.line} [{sec.kind}] (layer {i})"
            prev = out_channels[-1] if out_channels else channels
            layer, offset = self._build(sec, i, prev, out_channels, weights, offset, where)
            self.layers.append(layer)
            out_channels.append(layer.channels)
        if offset != weights.size:
            raise ValueError(f"{name}: the weights hold {weights.size} parameters, the cfg uses "
                             f"{offset}: not this cfg's weights file")
        if not any(layer.output is not None for layer in self.layers):
            raise ValueError(f"{name}: expected at least one [yolo] or [region] section")
        used = {j for layer in self.layers for j in layer.inputs}
        self.keep = frozenset(used)
        self.output_specs = tuple(layer.output for layer in self.layers
                                  if layer.output is not None)

    def _build(self, sec: Section, i: int, prev: int, out_channels: list[int],
               weights: NDArray[np.float32], offset: int, where: str) -> tuple[_Layer, int]:
        kind = sec.kind

        def index(v: float) -> int:
            j = int(v) + i if v < 0 else int(v)
            if not 0 <= j < i:
                raise ValueError(f"{where}: layer index {int(v)} is not an earlier layer")
            return j

        if kind == "convolutional":
            size, filters = sec.integer("size", 1), sec.integer("filters", 1)
            stride, groups = sec.integer("stride", 1), sec.integer("groups", 1)
            padding = size // 2 if sec.integer("pad", 0) else sec.integer("padding", 0)
            bn = sec.integer("batch_normalize", 0) == 1
            if prev % groups:
                raise ValueError(f"{where}: groups {groups} does not divide {prev} channels")
            n_kernel = filters * (prev // groups) * size * size
            need = filters * (4 if bn else 1) + n_kernel
            if offset + need > weights.size:
                raise ValueError(f"{where}: the weights file ends before this layer (needs "
                                 f"{need} more parameters, {weights.size - offset} left): not "
                                 f"this cfg's weights file")
            chunk = weights[offset:offset + need].astype(np.float64)
            bias = chunk[:filters]
            kernel = chunk[-n_kernel:].reshape(filters, prev // groups, size, size)
            if bn:
                scales, mean, var = (chunk[filters * k:filters * (k + 1)] for k in (1, 2, 3))
                factor = scales / np.sqrt(var + BN_EPS)
                kernel = kernel * factor[:, None, None, None]
                bias = bias - mean * factor
            conv = nn.Conv2d(prev, filters, size, stride, padding, groups=groups)
            conv.weight = nn.Parameter(torch.from_numpy(kernel.astype(np.float32)),
                                       requires_grad=False)
            conv.bias = nn.Parameter(torch.from_numpy(bias.astype(np.float32)),
                                     requires_grad=False)
            act = _activation(sec.options.get("activation", "linear"), where)
            self.convs.append(nn.Sequential(conv, act))
            return _Layer(kind, conv=len(self.convs) - 1, channels=filters), offset + need
        if kind == "maxpool":
            size = sec.integer("size", 1)
            stride = sec.integer("stride", 1)
            pool = DarknetMaxPool(size, stride, sec.integer("padding", size - 1))
            return _Layer(kind, pool, channels=prev), offset
        if kind == "route":
            inputs = tuple(index(v) for v in sec.numbers("layers"))
            if not inputs:
                raise ValueError(f"{where}: layers: expected at least one layer index")
            groups, group_id = sec.integer("groups", 1), sec.integer("group_id", 0)
            if not 0 <= group_id < groups:
                raise ValueError(f"{where}: group_id: expected 0 .. {groups - 1}, got {group_id}")
            total = 0
            for j in inputs:
                if out_channels[j] % groups:
                    raise ValueError(f"{where}: groups {groups} does not divide layer {j}'s "
                                     f"{out_channels[j]} channels")
                total += out_channels[j] // groups
            return _Layer(kind, inputs=inputs, groups=groups, group_id=group_id,
                          channels=total), offset
        if kind == "shortcut":
            j = index(sec.get("from", 0))
            if sec.get("beta", 0.0) != 0.0 or "weights_type" in sec.options:
                raise ValueError(f"{where}: weighted shortcuts are not supported")
            if out_channels[j] != prev:
                raise ValueError(f"{where}: expected layer {j} to have {prev} channels like the "
                                 f"previous layer, got {out_channels[j]}")
            if (shortcut_act := sec.options.get("activation", "linear")) != "linear":
                raise ValueError(f"{where}: activation: expected linear, got {shortcut_act!r}")
            return _Layer(kind, inputs=(i - 1, j), alpha=sec.get("alpha", 1.0),
                          channels=prev), offset
        if kind == "upsample":
            stride = sec.integer("stride", 2)
            return _Layer(kind, nn.Upsample(scale_factor=stride, mode="nearest"),
                          channels=prev), offset
        if kind == "reorg":
            stride = sec.integer("stride", 2)
            return _Layer(kind, channels=prev * stride * stride, extra={"stride": stride}), offset
        if kind == "dropout":
            return _Layer(kind, nn.Identity(), channels=prev), offset
        if kind in ("yolo", "region"):
            return _Layer(kind, output=self._output_spec(sec, where), channels=prev), offset
        raise ValueError(f"{where}: unsupported section [{kind}]; expected one of "
                         f"{list(SUPPORTED)}")

    @staticmethod
    def _output_spec(sec: Section, where: str) -> OutputSpec:
        classes, num = sec.integer("classes", -1), sec.integer("num", -1)
        values = sec.numbers("anchors")
        if classes <= 0 or num <= 0 or len(values) != 2 * num:
            raise ValueError(f"{where}: expected classes > 0, num > 0 and 2 x num anchor values, "
                             f"got classes={classes}, num={num}, {len(values)} anchor values")
        pairs = [(values[2 * k], values[2 * k + 1]) for k in range(num)]
        if sec.kind == "region":
            if sec.integer("coords", 4) != 4 or "tree" in sec.options:
                raise ValueError(f"{where}: only coords=4 without a tree is supported")
            return OutputSpec(tuple(pairs), classes, sec.integer("softmax", 0) == 1, 1.0, True,
                              sec.get("thresh", 0.001), sec.integer("classfix", 0),
                              REGION_NMS)
        if sec.integer("new_coords", 0):
            raise ValueError(f"{where}: new_coords=1 (scaled YOLOv4) is not supported")
        mask = [int(m) for m in sec.numbers("mask")] or list(range(num))
        if any(not 0 <= m < num for m in mask):
            raise ValueError(f"{where}: mask: expected anchor indices 0 .. {num - 1}, got {mask}")
        return OutputSpec(tuple(pairs[m] for m in mask), classes, False,
                          sec.get("scale_x_y", 1.0), False, sec.get("thresh", 0.2), 0,
                          sec.get("nms_threshold", 0.0))

    def forward(self, x: Tensor) -> list[Tensor]:
        """(N, 3, H, W) RGB in [0, 1] (H, W multiples of the network's stride) to the raw input
        of every output layer, each (N, A (5 + K), h, w), in layer order (:meth:`decode` turns
        them into rows)."""
        saved: dict[int, Tensor] = {}
        heads: list[Tensor] = []
        for i, layer in enumerate(self.layers):
            if layer.kind == "route":
                parts = [saved[j] if layer.groups == 1 else
                         saved[j].chunk(layer.groups, dim=1)[layer.group_id]
                         for j in layer.inputs]
                x = parts[0] if len(parts) == 1 else torch.cat(parts, dim=1)
            elif layer.kind == "shortcut":
                x = x * layer.alpha + saved[layer.inputs[1]] if layer.alpha != 1.0 else \
                    x + saved[layer.inputs[1]]
            elif layer.kind == "reorg":
                x = reorg(x, layer.extra["stride"])
            elif layer.output is not None:
                heads.append(x)
            elif layer.conv >= 0:
                x = self.convs[layer.conv](x)
            elif layer.module is not None:
                x = layer.module(x)
            if i in self.keep:
                saved[i] = x
        return heads

    def decode(self, heads: list[Tensor], net_size: tuple[int, int]) -> list[Tensor]:
        """:meth:`forward`'s outputs to rows, each (N, R, 5 + K) float32, for a network input of
        ``net_size`` = (W, H)."""
        return [spec.rows(h, net_size) for spec, h in zip(self.output_specs, heads, strict=True)]


def suppress_in_layer(rows: NDArray[np.float32], *, thresh: float,
                      nms: float) -> NDArray[np.float32]:
    """OpenCV's in-layer NMS on one image's (R, 5 + K) rows: per class, among rows whose score
    exceeds ``thresh``, a row overlapping a better-scoring one by IoU > ``nms`` gets that class's
    score set to 0 (IoU of the fractional boxes; the same as in pixels)."""
    from objchange.core.boxes import batched_nms, from_darknet_cxcywh

    out = rows.copy()
    r, k = np.nonzero(rows[:, 5:] > thresh)
    if len(r) == 0:
        return out
    xyxy = from_darknet_cxcywh(rows[r, :4], width=1.0, height=1.0)
    kept = batched_nms(xyxy, rows[r, 5 + k], k, iou_threshold=nms)
    drop = np.ones(len(r), bool)
    drop[kept] = False
    out[r[drop], 5 + k[drop]] = 0.0
    return out


def load_darknet(cfg: str | Path, weights: str | Path, *,
                 cfg_text: str | None = None) -> DarknetNet:
    """An eval-mode :class:`DarknetNet` from a cfg file (or its ``cfg_text``) and a weights
    file."""
    text = Path(cfg).read_text(encoding="utf-8", errors="replace") if cfg_text is None else cfg_text
    return DarknetNet(text, read_weights_file(weights), name=f"cfg {cfg}").eval()


class DarknetRunner:
    """A darknet network ready to run batches on one device in one precision.

    On the CPU (where PyTorch has oneDNN) the convolutions are pre-packed in the precision's
    dtype with leaky / linear activations fused (:mod:`objchange.components.packed`); elsewhere
    the module runs under autocast (bf16 / fp16) or in fp32.

    Args:
        net: the loaded network (left unchanged).
        device: "cpu", "cuda" or "cuda:N".
        precision: "fp32", "bf16" or "fp16" (fp16: CUDA only).
    """

    def __init__(self, net: DarknetNet, *, device: str, precision: DarknetPrecision) -> None:
        import copy

        from objchange.components.packed import can_pack, pack_sequential

        if precision not in DARKNET_PRECISIONS:
            raise ValueError(f"precision: expected one of {list(DARKNET_PRECISIONS)}, "
                             f"got {precision!r}")
        if precision == "fp16" and not device.startswith("cuda"):
            raise ValueError(f"precision: fp16 runs on CUDA only, got device {device!r}")
        self.device, self.precision = device, precision
        self.dtype = {"fp32": torch.float32, "bf16": torch.bfloat16,
                      "fp16": torch.float16}[precision]
        self.packed = device == "cpu" and can_pack()
        if self.packed:
            run = copy.deepcopy(net)
            for k, block in enumerate(run.convs):
                run.convs[k] = pack_sequential(nn.Sequential(*block.children()), dtype=self.dtype)
            self.net = run
        else:
            self.net = copy.deepcopy(net).to(device)
        self.net.to(memory_format=torch.channels_last)  # type: ignore[call-overload]

    def __call__(self, images: NDArray[np.uint8]) -> list[NDArray[np.float32]]:
        """(N, H, W, 3) RGB uint8 images (already at the network input size) to the output
        rows, each (N, R, 5 + K) float32, after OpenCV's in-layer NMS where a layer has one."""
        if images.dtype != np.uint8 or images.ndim != 4 or images.shape[3] != 3:
            raise ValueError(f"images: expected uint8 (N, H, W, 3), got {images.dtype} "
                             f"{images.shape}")
        x = torch.from_numpy(np.ascontiguousarray(images)).to(self.device).permute(0, 3, 1, 2)
        x = x.float().div_(255.0)
        if self.packed:
            x = x.to(self.dtype)
        x = x.contiguous(memory_format=torch.channels_last)
        with torch.inference_mode(), torch.autocast(
                self.device.split(":")[0], dtype=self.dtype,
                enabled=not self.packed and self.precision != "fp32"):
            rows = self.net.decode(self.net(x), (int(x.shape[3]), int(x.shape[2])))
        out = [r.float().cpu().numpy() for r in rows]
        for spec, r in zip(self.net.output_specs, out, strict=True):
            if spec.nms > 0:
                for b in range(len(r)):
                    r[b] = suppress_in_layer(r[b], thresh=spec.thresh, nms=spec.nms)
        return out
