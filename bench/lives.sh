#!/usr/bin/env bash
# Whole lives side by side: `engram life` (the six built-in parts, the paper's budget) once
# per seed and arm, two at a time, each in a data directory of its own; every log is
# exported to OUT/SEED-ARM.jsonl.gz and the arms are paired life for life with
# bench/pair_logs.py (a part's run has the same design and heap seeds in every arm of a
# life seed).
#
#   bench/lives.sh OUT [SEEDS] [ARMS]      # default seeds 1-8, arms engram,paper,cold
#
# Arms: engram (the default: --transfer prior --infill cb), paper (--transfer nearest
# --infill eqi), cold (--transfer off, Engram's engine). A life already exported is kept,
# so a killed call continues. ENGRAM (default target/release/engram) names the binary;
# LIFE_ARGS adds arguments to every life (`LIFE_ARGS=--quick` tries the script in minutes).
set -euo pipefail
out=${1:?usage: bench/lives.sh OUT [SEEDS] [ARMS]}
seeds=${2:-$(seq -s, 1 8)}
arms=${3:-engram,paper,cold}
here=$(cd "$(dirname "$0")/.." && pwd)
engram=${ENGRAM:-$here/target/release/engram}
[ -x "$engram" ] || (cd "$here" && cargo build --release -q)
mkdir -p "$out"

one() {
    local seed=$1 arm=$2 flags
    case $arm in
        engram) flags=() ;;
        paper) flags=(--transfer nearest --infill eqi) ;;
        cold) flags=(--transfer off) ;;
        *) echo "unknown arm $arm (engram, paper, cold)" >&2; return 2 ;;
    esac
    local log=$out/$seed-$arm.jsonl.gz data=$out/data-$seed-$arm
    [ -s "$log" ] && return 0
    ENGRAM_BUS_DOMAIN=lives-$seed-$arm "$engram" --data "$data" life --seed "$seed" ${LIFE_ARGS:-} "${flags[@]}" --json \
        > "$out/$seed-$arm.json" 2> "$out/$seed-$arm.err"
    "$engram" --data "$data" export --out "$out/$seed-$arm.jsonl"
    gzip -f "$out/$seed-$arm.jsonl"
    rm -rf "$data"
    echo "life $seed $arm: done"
}
export -f one
export out engram
for seed in ${seeds//,/ }; do for arm in ${arms//,/ }; do echo "$seed $arm"; done; done |
    xargs -P 2 -L 1 bash -c 'one "$0" "$1"'

pair() { python3 "$here/bench/pair_logs.py" --per-log "$out/*-$1.jsonl.gz" "$out/*-$2.jsonl.gz"; }
has() { [[ ,$arms, == *,$1,* ]]; }
if has paper && has engram; then pair paper engram; fi
if has cold && has engram; then pair cold engram; fi
if has cold && has paper; then pair cold paper; fi
