#!/usr/bin/env bash
# Collect the studies' data sets of all five robots: training 480 x 250 (seed 0) and held-out
# 200 x 200 (seed 1), as <data>/<N>seg.zarr and <data>/<N>seg_test.zarr. Resumable.
#   bash tools/collect_datasets.sh data/paper paper
#   bash tools/collect_datasets.sh data/full full
set -euo pipefail
data=${1:?usage: collect_datasets.sh DATA_FOLDER full|paper [WORKERS]}
dynamics=${2:?usage: collect_datasets.sh DATA_FOLDER full|paper [WORKERS]}
workers=${3:-2}
mkdir -p "$data"
for n in 1 2 3 4 5; do
  for kind in train test; do
    if [ "$kind" = train ]; then out="$data/${n}seg.zarr"; args="--trajectories 480 --steps 250 --seed 0"
    else out="$data/${n}seg_test.zarr"; args="--trajectories 200 --steps 200 --seed 1"; fi
    resume=""; [ -d "$out" ] && resume="--resume"
    start=$(date +%s)
    rodocp collect "tendon_${n}seg" --dynamics "$dynamics" $args --workers "$workers" \
      --out "$out" $resume
    echo "tendon_${n}seg $kind: $(( $(date +%s) - start )) s"
  done
done
