"""Command-line options shared by the commands that run models (index, detect, demo, ...)."""

from __future__ import annotations

import argparse
from types import UnionType
from typing import Any, Literal, Union, get_args, get_origin

from objchange.components.config import ComponentConfig
from objchange.components.hardware import check_bf16_runs, resolve_device
from objchange.core.loc import DEFAULT_SOURCE_WEIGHTS, SourceWeights
from objchange.methods.options import COMPARE_WITH, LocOptions
from objchange.methods.registry import default_method, method_names

#: The flag of each component parameter whose flag is not ``--`` and the parameter with dashes.
FLAG_NAMES: dict[str, str] = {"bing_color": "--color"}


def model_flags() -> dict[str, str]:
    """The flag of every component parameter (:meth:`ComponentConfig.parameters`), e.g.
    ``{"yolo_confidence": "--yolo-confidence", "bing_color": "--color", ...}``."""
    return {f.parameter: FLAG_NAMES.get(f.parameter, "--" + f.parameter.replace("_", "-"))
            for f in ComponentConfig.parameters()}


def number(text: str) -> int | float:
    """A command-line number: an int where the text is one (``8``), else a float (``8.5``), as
    an option with an int default holds it (a whole number keeps the default's fingerprint)."""
    try:
        return int(text)
    except ValueError:
        return float(text)


def _argument_kind(hint: Any, default: Any) -> dict[str, Any]:
    """``choices`` (a Literal) or ``type`` of an option of type ``hint`` (None allowed) and
    ``default`` (a float option with an int default reads whole numbers as ints)."""
    if get_origin(hint) in (Union, UnionType):
        (hint,) = (a for a in get_args(hint) if a is not type(None))
    if get_origin(hint) is Literal:
        return {"choices": list(get_args(hint))}
    return {"type": number if hint is float and isinstance(default, int) else hint}


def add_model_options(p: argparse.ArgumentParser) -> None:
    """Options that choose the models (they decide what the store holds): one per component
    parameter, with its default, choices and help."""
    g = p.add_argument_group("models")
    flags = model_flags()
    for f in ComponentConfig.parameters():
        shown = "" if f.default is None else f" (default {f.default})"
        g.add_argument(flags[f.parameter], dest=f.parameter, default=f.default,
                       help=(f.help + shown).replace("%", "%%"),
                       **_argument_kind(f.hint, f.default))


def add_detector_options(p: argparse.ArgumentParser) -> None:
    """Options of the LOC stage."""
    g = p.add_argument_group("change detection")
    g.add_argument("--compare-with", choices=list(COMPARE_WITH), default="same-source",
                   help="reference objects a query object is compared with")
    g.add_argument("--unsupervised-weight", type=float,
                   default=DEFAULT_SOURCE_WEIGHTS["unsupervised"],
                   help="grid weight of BING objects (supervised: 1)")


def add_method_option(p: argparse.ArgumentParser) -> None:
    """``--method``, with the registry's names and default."""
    p.add_argument("--method", choices=list(method_names()), default=default_method().name,
                   help=f"change-detection method (default {default_method().name}; "
                   "`objchange methods` lists them)")


def component_config(args: argparse.Namespace) -> ComponentConfig:
    """The ComponentConfig the model options describe, each option checked before any model is
    loaded (an InputError naming the option's parameter, which the CLI turns into its flag)."""
    flags = model_flags()
    config = ComponentConfig.from_flat(**{name: getattr(args, name) for name in flags})
    for name, precision in (("precision", config.lcf.precision),
                            ("yolo_precision", config.yolo.precision)):
        if precision == "bf16":
            check_bf16_runs(resolve_device(config.device), name=flags[name])
    return config


def loc_options(args: argparse.Namespace) -> LocOptions:
    """The LOC stage's options, checked by :class:`SourceWeights` (an InputError naming
    ``weights['unsupervised']``, which the CLI turns into ``--unsupervised-weight``)."""
    return LocOptions(compare_with=args.compare_with,
                      weights=SourceWeights({"unsupervised": args.unsupervised_weight}))


def parse_methods(text: str) -> list[str]:
    """A comma-separated list of registered method names, each checked."""
    names = [m.strip() for m in text.split(",") if m.strip()]
    valid = method_names()
    bad = [m for m in names if m not in valid]
    if bad or not names:
        raise ValueError(f"--methods: expected a comma-separated list of {list(valid)}, "
                         f"got {text!r}")
    return list(dict.fromkeys(names))

