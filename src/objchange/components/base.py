"""What a component is, the models' configuration, and the one registry of components.

A *component* is one kind of per-image result that methods compare: an LCF map, YOLO or BING
proposals, dense keypoints of one descriptor type. Each component module declares a class with a
``name``, a ``fingerprint`` (everything that determines its values: model files' sha256, options),
``compute`` (a prepared image -> the value, in working-image pixels), ``compute_many`` (the same
for a batch of images) and ``to_arrays`` /
``from_arrays`` (its (de)serialisation for the reference store), a ``stage`` (what its time
counts as, :mod:`objchange.core.timings`), and registers it with :func:`register_component` in
:data:`COMPONENTS`. :class:`ComponentSet` builds the registered components of a
configuration on first use; :mod:`objchange.components.cache` keeps their values.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Protocol, TypeVar

from numpy.typing import NDArray

from objchange.components.bing.model import ColorChoice
from objchange.core.prepare import PreparedImage
from objchange.core.registry import Registry
from objchange.core.resize import DEFAULT_LONG_SIDE

T = TypeVar("T")

#: Modules that register components (imported on first use of the registry).
COMPONENT_MODULES = ("objchange.components.lcf", "objchange.components.yolo",
                     "objchange.components.bing.component", "objchange.components.keypoints",
                     "objchange.components.thumbnail")


@dataclass(frozen=True)
class ComponentConfig:
    """Models and options of every component (the paper's choices are the defaults).

    LCF: ``backbone``, ``layer`` (None: pool5 / the backbone's default), ``lcf_weights``,
    ``device``, ``precision``. YOLO: ``yolo_cfg``, ``yolo_weights`` (None: packaged
    YOLOv3-tiny) or ``yolo_onnx`` (an ultralytics ONNX export; None: ``$OBJCHANGE_YOLO_ONNX``
    unless a darknet file is given), ``yolo_names`` (None: COCO / the ONNX metadata),
    ``yolo_confidence``, ``yolo_nms``, ``yolo_backend`` (darknet YOLO through "opencv" or
    "torch"; "auto": :mod:`objchange.components.yolo`), ``yolo_precision`` (the torch
    backend's: "auto" is fp16 on CUDA, fp32 on the CPU). BING: ``bing_model`` (None: the packaged
    model), ``bing_color``, ``bing_top`` (proposals kept, best first; the paper's 2,500).
    Keypoints: ``keypoint_step``, ``keypoint_patch``. ``long_side``: the working size.
    """

    long_side: int = DEFAULT_LONG_SIDE
    backbone: Literal["vgg16", "efficientnet-lite0"] = "vgg16"
    layer: str | None = None
    lcf_weights: Path | None = None
    device: Literal["auto", "cpu", "cuda"] = "auto"
    precision: Literal["auto", "fp32", "bf16"] = "auto"
    yolo_cfg: Path | None = None
    yolo_weights: Path | None = None
    yolo_onnx: Path | None = None
    yolo_names: Path | None = None
    yolo_confidence: float = 0.25
    yolo_nms: float = 0.45
    yolo_backend: Literal["auto", "opencv", "torch"] = "auto"
    yolo_precision: Literal["auto", "fp32", "bf16", "fp16"] = "auto"
    bing_model: Path | None = None
    bing_color: ColorChoice = "maxbgr"
    bing_top: int = 2500
    keypoint_step: float = 8
    keypoint_patch: float = 16


class Component(Protocol[T]):
    """One kind of per-image result (see the module docstring)."""

    @property
    def name(self) -> str: ...

    @property
    def stage(self) -> str:
        """The timing stage its time counts under (:mod:`objchange.core.timings`), e.g.
        ``"lcf"``."""
        ...

    def fingerprint(self) -> dict[str, Any]:
        """JSON-ready settings that determine the values (model file hashes, options)."""
        ...

    def compute(self, image: PreparedImage) -> T:
        """The value for ``image``, in its working-image pixels."""
        ...

    def compute_many(self, images: Sequence[PreparedImage]) -> list[T]:
        """The values for many images, in order (the CNN components batch them)."""
        ...

    def to_arrays(self, value: T) -> dict[str, NDArray[Any]]: ...

    def from_arrays(self, arrays: dict[str, NDArray[Any]]) -> T: ...


ComponentFactory = Callable[[ComponentConfig], Component[Any]]
F = TypeVar("F", bound=ComponentFactory)
#: Every component's factory (called with the ComponentConfig), by name; the modules of
#: :data:`COMPONENT_MODULES` load on first lookup.
COMPONENTS: Registry[ComponentFactory] = Registry("component", modules=COMPONENT_MODULES)


def register_component(name: str) -> Callable[[F], F]:
    """Class decorator: register a component factory (called with the ComponentConfig)."""
    def decorate(factory: F) -> F:
        COMPONENTS.register(name, factory)
        return factory
    return decorate


def component_names() -> tuple[str, ...]:
    """Every registered component name."""
    return COMPONENTS.names()


class ComponentSet:
    """The components of one configuration, each built on first use (models load lazily)."""

    def __init__(self, config: ComponentConfig | None = None) -> None:
        self.config = ComponentConfig() if config is None else config
        self._built: dict[str, Component[Any]] = {}

    def __getitem__(self, name: str) -> Component[Any]:
        if name not in self._built:
            self._built[name] = COMPONENTS.get(name)(self.config)
        return self._built[name]
