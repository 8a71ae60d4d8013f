"""The demo: change detection on the embedded demo pair (:mod:`objchange.datasets.demo`), scored
against its known change and written with its two input images."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from objchange.components.config import ComponentConfig
from objchange.datasets.demo import DemoPair, demo_pair
from objchange.detector import ChangeDetector
from objchange.eval.protocol import change_cells, pair_scores
from objchange.io.image_files import encode_image
from objchange.render.outputs import write_detection
from objchange.result import ChangeResult

#: The demo's input images, written beside the detection files.
DEMO_INPUTS = ("reference.png", "query.png")
#: The fraction of cells in the demo's mask.
DEMO_TOP = 0.1


@dataclass(frozen=True, eq=False)
class DemoRun:
    """What :func:`run_demo` found.

    Attributes:
        pair: the demo pair.
        result: the change result of its query against its reference.
        hit: cells of the known change among the top :data:`DEMO_TOP` LOC cells.
        cells: cells of the known change.
        ap: the average precision of the LOC grid against the known change's cells (None:
            undefined).
        files: the files written, by name (detect's outputs and :data:`DEMO_INPUTS`).
    """

    pair: DemoPair
    result: ChangeResult
    hit: int
    cells: int
    ap: float | None
    files: dict[str, Path]

    @property
    def found(self) -> bool:
        """Whether any cell of the known change is among the top cells."""
        return self.hit > 0


def run_demo(out: Path, *, method: str | None = None, config: ComponentConfig | None = None
             ) -> DemoRun:
    """Detect the demo pair's change with ``method`` (None: the default) and write the outputs
    and the two input images into ``out``."""
    pair = demo_pair()
    result = ChangeDetector(method, config=config).detect(pair.reference, pair.query)
    truth = change_cells(pair.change, result.grid)
    hit = int((result.mask(top=DEMO_TOP) & truth).sum())
    ap = pair_scores(result.loc, truth).ap
    inputs = dict(zip(DEMO_INPUTS, (encode_image(pair.reference), encode_image(pair.query)),
                      strict=True))
    files, _ = write_detection(result, pair.reference, pair.query, out, extra=inputs)
    return DemoRun(pair, result, hit, int(truth.sum()), ap,
                   {**files, **{name: out / name for name in DEMO_INPUTS}})
