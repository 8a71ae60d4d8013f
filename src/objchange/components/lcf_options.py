"""The ``lcf`` component's options (:class:`LcfOptions`), checked without importing PyTorch."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar, Literal, get_args

from objchange.components.hardware import PRECISIONS, Precision
from objchange.components.layers import BACKBONE_LAYERS
from objchange.components.options import check_choice, check_path, option

BackboneName = Literal["vgg16", "efficientnet-lite0"]
BACKBONES: tuple[BackboneName, ...] = get_args(BackboneName)
DEFAULT_LAYERS: dict[BackboneName, str] = {"vgg16": "pool5", "efficientnet-lite0": "stage7"}
#: The finer map of the ``lcf_fine`` component per backbone: VGG-16's conv5_3 (stride 16, the
#: map pool5 max-pools); EfficientNet-Lite0 has no finer layer, so its default layer.
FINE_LAYERS: dict[BackboneName, str] = {"vgg16": "conv5_3", "efficientnet-lite0": "stage7"}


@dataclass(frozen=True)
class LcfOptions:
    """The backbone, its layer, its weights file and its precision (library parameters
    ``backbone``, ``layer``, ``lcf_weights``, ``precision``).

    Raises InputError naming the parameter when a value is out of its domain.
    """

    prefix: ClassVar[str] = ""

    backbone: BackboneName = option("vgg16", "the CNN whose feature map is the LCF")
    layer: str | None = option(
        None, "feature layer (vgg16: pool5 | conv5_3; efficientnet-lite0: stage7 | head; "
        "default: the first)")
    weights: Path | None = option(
        None, "backbone weights (.onnx, torchvision .pth, Keras .h5)", parameter="lcf_weights")
    precision: Precision = option(
        "auto", "the backbone's precision (auto: bf16 where the hardware runs it natively)")

    def __post_init__(self) -> None:
        check_choice(self, "backbone", BACKBONES)
        if self.layer is not None:
            check_choice(self, "layer", sorted(BACKBONE_LAYERS[self.backbone]))
        check_path(self, "weights")
        check_choice(self, "precision", PRECISIONS)
