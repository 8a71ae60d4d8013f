"""``objchange index``: compute and store reference images' proposals and features (offline), and
put each image into the store's reference map (path, descriptor, optional position) for
``objchange drive``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from objchange.cli.options import add_model_options, component_config, parse_methods
from objchange.components.base import ComponentSet
from objchange.components.cache import ComponentCache
from objchange.core.image import check_image_file
from objchange.core.locations import local_path
from objchange.core.prepare import prepare_image
from objchange.drive.indexing import descriptor_digest, index_reference
from objchange.drive.positions import Position, read_positions
from objchange.drive.refmap import ReferenceMap
from objchange.io.image_keys import ImageKeys
from objchange.io.progress import Progress
from objchange.io.store import ReferenceStore
from objchange.methods.registry import components_of, default_method
from objchange.run.tasks import image_batches


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "index", help="store reference images' proposals and features",
        description="Computes each reference image's proposals and features once and stores "
        "them (keyed by image content and model fingerprint); already stored ones are skipped.")
    p.add_argument("references", type=Path, nargs="+", metavar="REFERENCE", help="images")
    p.add_argument("--db", required=True, help="store file (SQLite, a local file)")
    p.add_argument("--methods", default=default_method().name,
                   help="comma-separated methods whose components to store (default "
                   f"{default_method().name})")
    p.add_argument("--batch", type=int, default=4,
                   help="images that go through the CNNs together (default 4)")
    p.add_argument("--positions", type=Path, default=None, metavar="CSV",
                   help="CSV of each image's position: header image plus x,y (metres) or "
                   "lat,lon (degrees), optional heading (degrees); paths relative to the CSV")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    p.add_argument("--json", action="store_true",
                   help="print a JSON summary (images, entries added, entries in the store)")
    add_model_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    args.db = local_path(args.db, name="--db",
                         why="the store is one SQLite file, which needs a local disk")
    methods = parse_methods(args.methods)
    names = components_of(methods)
    if args.batch < 1:
        raise ValueError(f"--batch: expected 1 or more, got {args.batch}")
    for path in args.references:
        check_image_file(path, name="REFERENCE")
    positions: list[Position | None] = [None] * len(args.references)
    if args.positions is not None:
        given = read_positions(args.positions, args.references)
        positions = list(given)
    config = component_config(args)
    with ReferenceStore(args.db) as store:
        if store.read_only:
            raise ValueError(f"--db: expected a store that can be written, got the read-only "
                             f"{args.db} (index stores into it)")
        refmap = ReferenceMap(store)
        if args.positions is not None:
            refmap.check_kind(given[0].kind)
        components = ComponentSet(config)
        cache = ComponentCache(components, store)
        keys = ImageKeys(store)
        needed = [components[n] for n in dict.fromkeys((*names, "lcf"))]  # lcf: descriptors
        lcf = components["lcf"]
        digest = descriptor_digest(cache, lcf)
        added = 0  # entries this process stored (not those another process added meanwhile)
        mapped = 0
        where = {str(p): k for k, p in enumerate(args.references)}
        batches = image_batches([str(p) for p in args.references], args.batch)
        for batch in Progress(batches, total=len(batches), label="index",
                              enabled=not (args.quiet or args.json)):
            images = [prepare_image(p, long_side=cache.long_side, name=f"REFERENCE {p}",
                                    keys=keys) for p in batch]
            added += cache.ensure_many(images, needed)
            for path, image in zip(batch, images, strict=True):
                mapped += index_reference(refmap, cache, lcf, image, path=path,
                                          position=positions[where[path]], digest=digest)
                cache.forget(image)
        total = len(store)
        in_map = len(refmap)
    if args.json:
        print(json.dumps({"images": len(args.references), "added": added, "entries": total,
                          "mapped": mapped, "reference_map": in_map, "db": str(args.db)}))
    elif not args.quiet:
        print(f"{len(args.references)} images, {added} entries added to {args.db}; "
              f"{mapped} new in its reference map ({in_map} images"
              + (", with positions)" if args.positions is not None else ")"))
    return 0
