#!/usr/bin/env bash
# Builds the development sets of issues 19 - 21 from ../shared/data and evaluates the paper's
# object methods and the default on each, every image's components in one store (written
# outside the repository). The sections of benchmarks/README.md that name /work/devdata used
# this script with OUT=/work/devdata.
# Usage: benchmarks/build_dev_sets.sh [OUT]   (default /tmp/objchange-devdata)
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
out=${1:-/tmp/objchange-devdata}
cd "$root"
b=.venv/bin/objchange
cdnet=../shared/data/cdnet2014
mkdir -p "$out"
$b dataset cdnet $cdnet/baseline/pedestrians --out "$out/pedestrians.json" --frame-step 14
$b dataset cdnet $cdnet/cameraJitter/traffic --out "$out/traffic.json" --frame-step 12
$b dataset cdnet $cdnet/dynamicBackground/fall --out "$out/fall.json" --frame-step 2
$b dataset pcd ../shared/data/pcd/TSUNAMI-dev --out "$out/tsunami.json"
.venv/bin/python benchmarks/make_dev_benchmark.py --out "$out/kitti"
methods=aligned,hybrid,supervised,unsupervised,pointwise
for name in pedestrians traffic fall tsunami kitti; do
  manifest="$out/$name.json"
  [ "$name" = kitti ] && manifest="$out/kitti/manifest.json"
  $b evaluate "$manifest" --methods $methods --db "$out/store.sqlite" --out "$out/base-$name" \
    --no-pictures
done
