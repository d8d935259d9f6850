#!/usr/bin/env bash
# The README's front table, re-run on the disjoint random streams (issue #45): the realistic
# scenario of studies/control_quality.py, the paper's dynamics on 1-5 segments (50 targets) and
# the full physics on 1-3 segments (20 targets), cheap cells first. The run logs are committed
# in studies/results/*/logs/, so a new machine resumes them (the data are collected again, to
# the same bits). Resumable: run it again after an interruption.
#   bash tools/headline_runs.sh DATA_FOLDER [WORKERS]
set -euo pipefail
data=${1:?usage: headline_runs.sh DATA_FOLDER [WORKERS]}
workers=${2:-2}
cd "$(dirname "$0")/.."
KOOPMAN="Koopman MPC;offset-free Koopman MPC;open loop;oracle: true target tensions"
RTI="NMPC, RTI, 5 nodes/segment, refresh 3"
IPOPT="NMPC (IPOPT), 5 nodes/segment"
QS="quasi-static"
STRAIN="learned strain model, RTI"
paper() {  # paper's dynamics, 50 targets
  python studies/control_quality.py --dynamics paper --scenario realistic --targets 50 \
    --data "$data/paper" --log-dir studies/results/paper_dynamics/logs --workers "$workers" "$@"
}
full() {  # full physics, 20 targets
  python studies/control_quality.py --dynamics full --scenario realistic --targets 20 \
    --data "$data/full" --log-dir studies/results/logs --workers "$workers" "$@"
}
paper --segments 1,2,3,4,5 --controllers "$KOOPMAN"
full --segments 1,2,3 --controllers "$KOOPMAN"
paper --segments 1,2,3 --controllers "$RTI" --targets-of "$RTI=20"
paper --segments 4,5 --controllers "$RTI" --targets-of "$RTI=5"
full --segments 1,2,3 --controllers "$STRAIN"
full --segments 1,2 --controllers "$RTI"
paper --segments 1 --controllers "$IPOPT;$QS"
paper --segments 2 --controllers "$IPOPT;$QS" --targets-of "$IPOPT=10"
paper --segments 3 --controllers "$IPOPT;$QS" --targets-of "$IPOPT=2" --targets-of "$QS=10"
paper --segments 4,5 --controllers "$IPOPT;$QS" --targets-of "$IPOPT=1" --targets-of "$QS=3"
full --segments 1 --controllers "$IPOPT;$QS" --targets-of "$IPOPT=2" --targets-of "$QS=5"
full --segments 2 --controllers "$QS" --targets-of "$QS=3"
full --segments 3 --controllers "$RTI"
