"""The layers an LCF can be read from, per backbone: (output index in the network's
``features``, stride in pixels). Kept apart from :mod:`objchange.components.backbone` so that
options are checked, and fingerprints made, without importing PyTorch."""

from __future__ import annotations

VGG16_LAYERS: dict[str, tuple[int, int]] = {"conv5_3": (29, 16), "pool5": (30, 32)}
LITE0_LAYERS: dict[str, tuple[int, int]] = {"stage7": (15, 32), "head": (16, 32)}
BACKBONE_LAYERS: dict[str, dict[str, tuple[int, int]]] = {
    "vgg16": VGG16_LAYERS, "efficientnet-lite0": LITE0_LAYERS}
