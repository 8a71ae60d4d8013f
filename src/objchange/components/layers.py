"""The layers an LCF can be read from, per backbone: (output index in the network's
``features``, stride in pixels). Kept apart from :mod:`objchange.components.backbone` so that
options are checked, and fingerprints made, without importing PyTorch."""

from __future__ import annotations

VGG16_LAYERS: dict[str, tuple[int, int]] = {"conv5_3": (29, 16), "pool5": (30, 32)}
LITE0_LAYERS: dict[str, tuple[int, int]] = {"stage7": (15, 32), "head": (16, 32)}
BACKBONE_LAYERS: dict[str, dict[str, tuple[int, int]]] = {
    "vgg16": VGG16_LAYERS, "efficientnet-lite0": LITE0_LAYERS}

# (Keras layer name, input channels, output channels) of the 13 VGG-16 convolutions, in order.
VGG16_CONVS: tuple[tuple[str, int, int], ...] = (
    ("block1_conv1", 3, 64), ("block1_conv2", 64, 64),
    ("block2_conv1", 64, 128), ("block2_conv2", 128, 128),
    ("block3_conv1", 128, 256), ("block3_conv2", 256, 256), ("block3_conv3", 256, 256),
    ("block4_conv1", 256, 512), ("block4_conv2", 512, 512), ("block4_conv3", 512, 512),
    ("block5_conv1", 512, 512), ("block5_conv2", 512, 512), ("block5_conv3", 512, 512),
)
