"""The pairs of a batch detection (no ground truth needed): from a pairs file or from two folders
matched by file name.

- A CSV file with a header holding ``reference`` and ``query`` (and optionally ``name``), one
  pair a row; relative paths are against the CSV's folder.
- A pair manifest (``.json``, :func:`objchange.io.manifest.load_manifest`); its change boxes are
  not used, the ids name the pairs.
- Two folders: a query and a reference pair up when their file names agree without the suffix
  (``a.png`` with ``a.jpg``), as for ``objchange dataset folder``.

Each pair gets an output folder name (:attr:`DetectPair.name`) made safe by
:func:`objchange.io.paths.safe_names`: the given name, else the query's stem when the stems are
distinct, else ``<reference stem>_<query stem>``, else the pair's number.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path, PurePath

from objchange.core.errors import InputError, InputFileMissing
from objchange.core.locations import Location, location, resolve
from objchange.io.image_files import images_by_stem
from objchange.io.paths import safe_names

#: Columns of a pairs CSV (``name`` is optional).
CSV_COLUMNS = ("reference", "query")


@dataclass(frozen=True)
class DetectPair:
    """One pair of a batch: its output folder name (a safe file-name component) and images."""

    name: str
    reference: Location
    query: Location


def _stem(loc: Location) -> str:
    return PurePath(str(loc)).stem


def name_pairs(pairs: Sequence[tuple[str | None, Location, Location]]) -> list[DetectPair]:
    """(given name or None, reference, query) triples as :class:`DetectPair` with distinct safe
    names (see the module docstring); given names must be distinct."""
    given = [n for n, _, _ in pairs if n is not None]
    if len(set(given)) != len(given):
        twice = next(n for n in given if given.count(n) > 1)
        raise ValueError(f"pairs: expected distinct pair names, got {twice!r} twice")
    options = ([_stem(q) for _, _, q in pairs],
               [f"{_stem(r)}_{_stem(q)}" for _, r, q in pairs],
               [str(k + 1) for k in range(len(pairs))])
    texts = next(o for o in options if len(set(o)) == len(o))
    texts = [n if n is not None else t for (n, _, _), t in zip(pairs, texts, strict=True)]
    if len(set(texts)) != len(texts):  # a given name equals a derived one
        texts = [n if n is not None else f"{k + 1}-{t}"
                 for k, ((n, _, _), t) in enumerate(zip(pairs, texts, strict=True))]
    names = safe_names(texts)
    return [DetectPair(names[t], r, q) for t, (_, r, q) in zip(texts, pairs, strict=True)]


def read_pairs_csv(path: Path, *, name: str = "pairs") -> list[DetectPair]:
    """The pairs of a CSV file (see the module docstring); errors name ``name`` and the line."""
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            fields = tuple(reader.fieldnames or ())
            if not set(CSV_COLUMNS) <= set(fields):
                got = ",".join(fields) or "none"
                raise InputError(name, f"expected a CSV header with the columns "
                                 f"reference,query (and optionally name) in {path}, got {got}")
            triples: list[tuple[str | None, Location, Location]] = []
            for line, row in enumerate(reader, start=2):
                cells = {k: (row.get(k) or "").strip() for k in (*CSV_COLUMNS, "name")}
                for key in CSV_COLUMNS:
                    if not cells[key]:
                        raise InputError(name, f"{path} line {line}: expected a {key} path, "
                                         f"got an empty cell")
                triples.append((cells["name"] or None,
                                resolve(path.resolve().parent, cells["reference"]),
                                resolve(path.resolve().parent, cells["query"])))
    except UnicodeDecodeError as exc:
        raise InputError(name, f"expected a UTF-8 CSV file, got {path} ({exc})") from exc
    if not triples:
        raise InputError(name, f"expected at least one pair in {path}, got none")
    return name_pairs(triples)


def read_pairs(path: str | Path, *, name: str = "pairs") -> list[DetectPair]:
    """The pairs of a ``.csv`` pairs file or a ``.json`` pair manifest."""
    p = Path(path)
    if not p.is_file():
        raise InputFileMissing(name, f"no such file: {p}")
    if p.suffix.lower() == ".csv":
        return read_pairs_csv(p, name=name)
    if p.suffix.lower() == ".json":
        from objchange.io.manifest import load_manifest

        manifest = load_manifest(p, check_images=False)
        if not manifest.pairs:
            raise InputError(name, f"expected at least one pair in {p}, got none")
        return name_pairs([(pair.id, pair.reference, pair.query) for pair in manifest.pairs])
    raise InputError(name, f"expected a .csv pairs file or a .json pair manifest, got {p}")


def folder_pairs(references: str | Path, queries: str | Path
                 ) -> tuple[list[DetectPair], list[Path]]:
    """(pairs of the images of ``queries`` and ``references`` whose names agree without the
    suffix, in name order; the images of either folder without a partner)."""
    refs = images_by_stem(Path(references), name="references")
    qrys = images_by_stem(Path(queries), name="queries")
    common = sorted(set(refs) & set(qrys))
    if not common:
        raise InputError("queries", f"expected images whose names (without the suffix) match "
                         f"those of the reference images in {references}, got {len(qrys)} "
                         f"images and no match")
    alone = sorted([p for s, p in refs.items() if s not in qrys]
                   + [p for s, p in qrys.items() if s not in refs])
    pairs = name_pairs([(s, location(refs[s]), location(qrys[s])) for s in common])
    return pairs, alone
