"""The models' configuration: every component's options and the working size, in one value.

:class:`ComponentConfig` is made of each component's own options class (each checks its fields
and owns its defaults: :class:`~objchange.components.lcf_options.LcfOptions`,
:class:`~objchange.components.yolo.options.YoloOptions`,
:class:`~objchange.components.bing.options.BingOptions`,
:class:`~objchange.components.keypoint_options.KeypointOptions`), the working size
``long_side`` (the one holder of it: the component cache and the prepared images take it from
here) and the CNNs' ``device``. Every option also has a flat *parameter* name (``backbone``,
``lcf_weights``, ``yolo_nms``, ``bing_top``, ``keypoint_step``, ...), what
:meth:`ComponentConfig.from_flat` takes and the errors name.

Example::

    ComponentConfig.from_flat(long_side=512, yolo_confidence=0.3, bing_top=1000)
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, cast

from objchange.components.bing.options import BingOptions
from objchange.components.hardware import DEVICES, Device
from objchange.components.keypoint_options import KeypointOptions
from objchange.components.lcf_options import LcfOptions
from objchange.components.options import OptionField, check, check_choice, option, option_fields
from objchange.components.yolo.options import YoloOptions
from objchange.core.errors import InputError
from objchange.core.resize import DEFAULT_LONG_SIDE, DEFAULT_MULTIPLE, MAX_LONG_SIDE


@dataclass(frozen=True)
class ComponentConfig:
    """Models and options of every component (the paper's choices are the defaults).

    Attributes:
        lcf, yolo, bing, keypoints: each component's options (see the module docstring).
        long_side: the working size's longer side (a multiple of 32, from 32 to 4096).
        device: where the CNNs run: "auto" (CUDA when available), "cpu" or "cuda".

    Raises InputError naming the flat parameter of a bad value.
    """

    lcf: LcfOptions = field(default_factory=LcfOptions)
    yolo: YoloOptions = field(default_factory=YoloOptions)
    bing: BingOptions = field(default_factory=BingOptions)
    keypoints: KeypointOptions = field(default_factory=KeypointOptions)
    long_side: int = option(
        DEFAULT_LONG_SIDE, f"working size's longer side (a multiple of {DEFAULT_MULTIPLE}, at "
        f"most {MAX_LONG_SIDE})")
    device: Device = option("auto", "where the CNNs run (auto: CUDA when available)")

    def __post_init__(self) -> None:
        for part in _parts():
            value = getattr(self, part.name)
            if not isinstance(value, part.type):
                raise InputError(part.name, f"expected a {part.type.__name__}, got "
                                 f"{type(value).__name__}")
        side = self.long_side
        check(self, "long_side", isinstance(side, int) and not isinstance(side, bool)
              and DEFAULT_MULTIPLE <= side <= MAX_LONG_SIDE and side % DEFAULT_MULTIPLE == 0,
              f"a multiple of {DEFAULT_MULTIPLE} from {DEFAULT_MULTIPLE} to {MAX_LONG_SIDE}")
        check_choice(self, "device", DEVICES)

    @classmethod
    def parameters(cls) -> tuple[OptionField, ...]:
        """Every option by its flat parameter, in order: each component's, then the working size
        and the device."""
        nested = tuple(f for part in _parts() for f in option_fields(part.type))
        return nested + option_fields(cls)

    @classmethod
    def from_flat(cls, **values: Any) -> ComponentConfig:
        """The configuration of the flat parameters given (the others at their defaults);
        InputError for a name that is no parameter."""
        known = {f.parameter for f in cls.parameters()}
        for name in values:
            if name not in known:
                raise InputError(name, f"not a component option; expected one of "
                                 f"{sorted(known)}")
        parts = {part.name: part.type(**{f.name: values[f.parameter]
                                         for f in option_fields(part.type)
                                         if f.parameter in values})
                 for part in _parts()}
        own = {f.name: values[f.parameter] for f in option_fields(cls) if f.parameter in values}
        return cls(**parts, **own)

    def flat(self) -> dict[str, Any]:
        """``{parameter: value}`` of every option (what :meth:`from_flat` takes)."""
        return dict(self._flat_items())

    def _flat_items(self) -> Iterator[tuple[str, Any]]:
        for part in _parts():
            options = getattr(self, part.name)
            yield from ((f.parameter, getattr(options, f.name)) for f in option_fields(part.type))
        yield from ((f.parameter, getattr(self, f.name)) for f in option_fields(type(self)))


@dataclass(frozen=True)
class _Part:
    name: str
    type: type[Any]


def _parts() -> tuple[_Part, ...]:
    """The options classes a ComponentConfig is made of (its fields made by an options class's
    default factory), in order."""
    return tuple(_Part(f.name, cast(type[Any], f.default_factory))
                 for f in fields(ComponentConfig) if f.default_factory is not MISSING)
