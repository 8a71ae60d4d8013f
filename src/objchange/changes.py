"""Change objects and the pair's verdict: plain data, what a user of a result reads first."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal, get_args

ChangeKind = Literal["appeared", "disappeared", "changed"]
CHANGE_KINDS: tuple[ChangeKind, ...] = get_args(ChangeKind)
ImageSide = Literal["query", "reference"]
IMAGE_SIDES: tuple[ImageSide, ...] = get_args(ImageSide)

#: The word a picture's caption uses for each kind (``new person 0.91``).
KIND_WORDS: dict[ChangeKind, str] = {"appeared": "new", "disappeared": "gone",
                                     "changed": "changed"}


def _check_unit(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and 0.0 <= value <= 1.0):
        raise ValueError(f"{name}: expected a number in [0, 1], got {value!r}")


@dataclass(frozen=True)
class ChangeObject:
    """One changed object.

    Attributes:
        box: (x1, y1, x2, y2) float, half-open pixels of the image named by ``image`` (the
            original image's pixels, not the working image's).
        kind: "appeared" (in the query, not in the reference), "disappeared" (in the reference,
            not in the query) or "changed" (both hold something different there).
        image: the image whose pixels ``box`` is in: "reference" for a disappeared object,
            "query" otherwise.
        label: a class name where a detector box matches the object, else None.
        score: calibrated probability-like score in [0, 1], comparable across images and
            methods.
    """

    box: tuple[float, float, float, float]
    kind: ChangeKind
    image: ImageSide
    label: str | None
    score: float

    def __post_init__(self) -> None:
        if len(self.box) != 4 or not all(math.isfinite(v) for v in self.box):
            raise ValueError(f"box: expected 4 finite numbers x1, y1, x2, y2, got {self.box!r}")
        if self.box[2] < self.box[0] or self.box[3] < self.box[1]:
            raise ValueError(f"box: expected x2 >= x1 and y2 >= y1, got {self.box!r}")
        if self.kind not in CHANGE_KINDS:
            raise ValueError(f"kind: expected one of {list(CHANGE_KINDS)}, got {self.kind!r}")
        if self.image not in IMAGE_SIDES:
            raise ValueError(f"image: expected one of {list(IMAGE_SIDES)}, got {self.image!r}")
        _check_unit("score", self.score)

    @property
    def caption(self) -> str:
        """A picture's caption: ``new person 0.91``, ``gone car 0.77``, ``new object 0.60``."""
        return f"{KIND_WORDS[self.kind]} {self.label or 'object'} {self.score:.2f}"

    def to_json(self) -> dict[str, Any]:
        return {"box": [round(float(v), 2) for v in self.box], "kind": self.kind,
                "image": self.image, "label": self.label, "score": score_json(self.score)}


@dataclass(frozen=True)
class Changes:
    """The change objects of a pair and the pair-level verdict.

    Attributes:
        objects: the change objects, highest score first.
        score: calibrated pair-level score in [0, 1] that something changed.
        threshold: the verdict's threshold on ``score``.
    """

    objects: tuple[ChangeObject, ...]
    score: float
    threshold: float

    def __post_init__(self) -> None:
        _check_unit("score", self.score)
        _check_unit("threshold", self.threshold)

    @property
    def changed(self) -> bool:
        """The verdict: whether the pair changed (``score >= threshold``)."""
        return self.score >= self.threshold

    def shown(self, *, limit: int = 10) -> tuple[ChangeObject, ...]:
        """The objects a picture or a summary shows: those whose score reaches ``threshold``
        (at most ``limit``, best first); where none does but the verdict is yes, the best one;
        none when the verdict is no. (``objects`` keeps every candidate for ranking metrics.)"""
        if limit < 1:
            raise ValueError(f"limit: expected a positive integer, got {limit!r}")
        if not self.changed:
            return ()
        confident = tuple(o for o in self.objects if o.score >= self.threshold)
        return (confident or self.objects[:1])[:limit]

    def to_json(self) -> dict[str, Any]:
        return {"changed": self.changed, "score": score_json(self.score),
                "threshold": self.threshold, "objects": [o.to_json() for o in self.objects]}


def score_json(score: float) -> float:
    """A score as result.json writes it: 4 significant digits, so that the small scores of
    objects far down a pair's list keep their order."""
    return float(f"{float(score):.4g}")


def changes_from_json(obj: Any, *, name: str) -> Changes:
    """A :class:`Changes` from its ``to_json`` form (result.json's ``"changes"``); ValueError
    naming ``name`` for a malformed one."""
    try:
        objects = tuple(ChangeObject(tuple(float(v) for v in o["box"]),  # type: ignore[arg-type]
                                     o["kind"], o["image"], o.get("label"), float(o["score"]))
                        for o in obj["objects"])
        return Changes(objects, float(obj["score"]), float(obj["threshold"]))
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ValueError(f"{name}: expected changes as result.json writes them "
                         f"({{'score', 'threshold', 'objects': [{{'box', 'kind', 'image', "
                         f"'label', 'score'}}]}}): {exc}") from exc
