#!/usr/bin/env bash
# Whole lives side by side: `engram life` (the six built-in parts, the paper's budget) once
# per seed and arm, two at a time, each in a data directory of its own; every finished
# life's log is exported to OUT/SEED-ARM.jsonl.gz and the arms are paired life for life
# with bench/pair_logs.py --per-log (a part's run has the same design and heap seeds in
# every arm of a life seed). The comparisons and the table of part × arm (mean over lives
# of each run's final mean, the source each part transferred from) cover every finished
# life in OUT, whichever call made it.
#
#   bench/lives.sh OUT [SEEDS] [ARMS]      # default seeds 1,…,8, arms engram,paper,cold
#
# Arms: engram (the default: --transfer prior --infill cb), paper (--transfer nearest
# --infill eqi), cold (--transfer off, Engram's engine). A life already exported is kept
# and a life that stopped is continued from its data directory (kept until its export),
# so a killed call goes on where it stopped. ENGRAM names the binary (default: a release
# build of this checkout, built first); LIFE_ARGS adds arguments to every life
# (`LIFE_ARGS=--quick` tries the script in a minute), recorded in OUT/args: an OUT made
# with other arguments is refused.
set -euo pipefail
out=${1:?usage: bench/lives.sh OUT [SEEDS] [ARMS]}
seeds=${2:-1,2,3,4,5,6,7,8}
arms=${3:-engram,paper,cold}
here=$(cd "$(dirname "$0")/.." && pwd)
if [ -z "${ENGRAM:-}" ]; then
    (cd "$here" && cargo build --release -q)
    ENGRAM=$here/target/release/engram
fi
mkdir -p "$out"
args="life args: ${LIFE_ARGS:-}"
if [ -e "$out/args" ] && [ "$(cat "$out/args")" != "$args" ]; then
    echo "$out was made with $(cat "$out/args"), not $args: use another OUT" >&2
    exit 2
fi
echo "$args" > "$out/args"

one() {
    set -euo pipefail
    local seed=$1 arm=$2 flags
    case $arm in
        engram) flags=() ;;
        paper) flags=(--transfer nearest --infill eqi) ;;
        cold) flags=(--transfer off) ;;
        *) echo "unknown arm $arm (engram, paper, cold)" >&2; return 2 ;;
    esac
    local log=$out/$seed-$arm.jsonl.gz data=$out/data-$seed-$arm
    if [ -s "$log" ]; then return 0; fi
    # The bus domain names this call too, so that two calls at once do not meet.
    if ! ENGRAM_BUS_DOMAIN=lives-$$-$seed-$arm "$ENGRAM" --data "$data" life --seed "$seed" \
        ${LIFE_ARGS:-} "${flags[@]}" --json > "$out/$seed-$arm.json" 2> "$out/$seed-$arm.err"; then
        echo "life $seed $arm failed (see $out/$seed-$arm.err); its data is kept in $data" >&2
        return 1
    fi
    "$ENGRAM" --data "$data" export --out "$out/$seed-$arm.jsonl" > /dev/null
    gzip -c "$out/$seed-$arm.jsonl" > "$log.partial"
    mv "$log.partial" "$log"
    rm -rf "$data" "$out/$seed-$arm.jsonl"
    echo "life $seed $arm: done"
}
export -f one
export out ENGRAM LIFE_ARGS
status=0
printf '%s\n' ${seeds//,/ } | sort -nu | while read -r seed; do
    for arm in ${arms//,/ }; do echo "$seed $arm"; done
done | xargs -P 2 -L 1 bash -c 'one "$0" "$1"' || status=$?

pair() {
    echo "== $2 minus $1, life for life"
    python3 "$here/bench/pair_logs.py" --per-log "$out/*-$1.jsonl.gz" "$out/*-$2.jsonl.gz"
}
has() { [[ ,$arms, == *,$1,* ]]; }
# Per part and arm: the mean over lives of the run's final mean, its sd over lives, and
# where the transfer came from (most often, how often, median PointNet distance).
python3 - "$out" ${arms//,/ } <<'PY'
import collections, glob, json, statistics, sys
out, arms = sys.argv[1], sys.argv[2:]
rows = collections.defaultdict(dict)
for arm in arms:
    by_part = collections.defaultdict(list)
    for path in sorted(glob.glob(f"{out}/*-{arm}.json")):
        if not glob.glob(path[:-len(".json")] + ".jsonl.gz"):
            continue  # not finished
        for run in json.load(open(path))["runs"]:
            by_part[run["part"]].append(run)
    for part, runs in by_part.items():
        means = [r["final_mean"] for r in runs if r["final_mean"] is not None]
        sources = collections.Counter(r["transfer_from"] for r in runs if r["transfer_from"])
        cell = f"{statistics.mean(means):.1f} ± {statistics.stdev(means):.1f} ({len(means)})" if len(means) > 1 else "–"
        if sources:
            name, count = sources.most_common(1)[0]
            d = statistics.median(r["distance"] for r in runs if r["transfer_from"] == name)
            cell += f", from {name} {count}/{len(runs)} (d {d:.1f})"
        rows[part][arm] = cell
print("| part | " + " | ".join(f"{a}: final mean ± sd over lives (lives), source" for a in arms) + " |")
print("|---" * (len(arms) + 1) + "|")
for part, cells in rows.items():
    print(f"| {part} | " + " | ".join(cells.get(a, "–") for a in arms) + " |")
PY
if has paper && has engram; then pair paper engram; fi
if has cold && has engram; then pair cold engram; fi
if has cold && has paper; then pair cold paper; fi
exit "$status"
