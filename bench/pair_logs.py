#!/usr/bin/env python3
"""Pairs the runs of two experiment logs (`engram export` JSONL, optionally gzipped) by
(part, arm, run seed, heap seed) and compares their final means (the mean of each run's
final evaluations): run k of a part and arm has the same seeds in every log of the same
experiment seed, so two engines' logs pair run for run. Either side may be a glob of
several logs (quoted), such as one `engram life` per seed: a life's run of a part has the
same seeds whatever the life's transfer and engine.

    python3 bench/pair_logs.py A.jsonl.gz B.jsonl.gz                 # every arm both logs have
    python3 bench/pair_logs.py A.jsonl.gz B.jsonl.gz --arms transfer-3:prior-3,cold:prior-3
    python3 bench/pair_logs.py 'lives/*-paper.jsonl.gz' 'lives/*-engram.jsonl.gz'

`--arms X:Y` pairs arm X of A with arm Y of B on the same part and seeds. Prints B − A:
mean difference, bootstrap 95 % interval (4 000 resamples), two-sided paired sign-flip p
((hits + 1) / (flips + 1) over 20 000 random flips), per arm and per part, and how many
runs of either log found no partner. With n units the smallest p a sign-flip test can
give is about 2 / 2^n, and a percentile bootstrap of few units is too narrow. Records
replicated from another cell (with an `origin`) are left out: their run ids are that
cell's.
"""
import argparse
import glob
import gzip
import json
import random
import statistics


def final_means(pattern):
    """{(part, arm, seed, heap seed): (final mean, infill)} of the finished runs of the
    logs that `pattern` names (a path or a glob)."""
    paths = sorted(glob.glob(pattern))
    if not paths:
        raise SystemExit(f"{pattern}: no such log")
    started, finished = {}, {}
    for path in paths:
        opener = gzip.open if path.endswith(".gz") else open
        with opener(path, "rt") as f:
            for line in f:
                record = json.loads(line)
                if record.get("origin"):
                    continue  # replicated from another cell of a fleet: its run ids are its own
                kind, p = record.get("type"), record.get("payload", {})
                run = (path, p.get("run"))
                if kind == "run_started":
                    started[run] = (p["object"], p.get("arm", ""), p["seed"], p["heap_seed"], p.get("infill") or "")
                elif kind == "run_finished":
                    scores = [s for s in p.get("final_scores") or [] if s is not None]
                    if scores:
                        finished[run] = statistics.mean(scores)
    out = {}
    for run, mean in finished.items():
        if run in started:
            key = started[run][:4]
            if key in out:
                raise SystemExit(f"{pattern}: two finished runs of {key}: the pairing would be ambiguous")
            out[key] = (mean, started[run][4], run[0])
    return out


def compare(d, rng):
    """Mean, bootstrap 95 % interval and sign-flip p of the paired differences `d`."""
    mean = statistics.mean(d)
    boot = sorted(statistics.mean(rng.choice(d) for _ in d) for _ in range(4000))
    observed, flips = abs(sum(d)), 20000
    hits = sum(abs(sum(x if rng.random() < 0.5 else -x for x in d)) >= observed - 1e-12 for _ in range(flips))
    return mean, boot[100], boot[3899], (hits + 1) / (flips + 1)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--arms", help="comma-separated ARM_A:ARM_B pairs (default: each arm both logs have, with itself)")
    ap.add_argument("--per-log", action="store_true",
                    help="test the mean difference of each of B's logs (one life each), not each run: "
                         "a life's parts learn from each other, so its runs are not independent")
    args = ap.parse_args()
    a, b = final_means(args.a), final_means(args.b)
    print("engines:", sorted({v[1] for v in a.values()}), "against", sorted({v[1] for v in b.values()}))
    if args.per_log:
        print("unit: one log of B (its pairs' mean difference), not one run")
    if args.arms:
        pairs = [tuple(x.split(":", 1)) for x in args.arms.split(",")]
    else:
        pairs = [(arm, arm) for arm in sorted({k[1] for k in a} & {k[1] for k in b})]
    for arm_a, arm_b in pairs:
        rng = random.Random(1)  # each comparison its own stream: the order of --arms does not matter
        rows = [(part, a[(part, arm_a, seed, heap)][0], v, log) for (part, arm, seed, heap), (v, _, log) in sorted(b.items())
                if arm == arm_b and (part, arm_a, seed, heap) in a]
        alone_a = sum(1 for (part, arm, seed, heap) in a if arm == arm_a and (part, arm_b, seed, heap) not in b)
        alone_b = sum(1 for (part, arm, seed, heap) in b if arm == arm_b and (part, arm_a, seed, heap) not in a)
        if len(rows) < 2:
            print(f"B {arm_b} - A {arm_a}: fewer than 2 pairs")
            continue
        if args.per_log:
            logs = sorted({r[3] for r in rows})
            d = [statistics.mean(y - x for _, x, y, q in rows if q == log) for log in logs]
            unit = f"{len(logs)} logs of {len(rows)} pairs"
        else:
            d = [y - x for _, x, y, _ in rows]
            unit = f"{len(rows)} pairs"
        if len(d) < 2:
            print(f"B {arm_b} - A {arm_a}: fewer than 2 units")
            continue
        m, lo, hi, p = compare(d, rng)
        print(f"B {arm_b} - A {arm_a}: {unit} ({alone_a} of A's, {alone_b} of B's runs unpaired), "
              f"A {statistics.mean(r[1] for r in rows):.1f} %, B {statistics.mean(r[2] for r in rows):.1f} %, "
              f"B - A {m:+.1f} [{lo:+.1f}, {hi:+.1f}], p {p:.2g}")
        for part in sorted({r[0] for r in rows}):
            rng = random.Random(1)
            of_part = [(x, y) for q, x, y, _ in rows if q == part]
            d = [y - x for x, y in of_part]
            means = (f"A {statistics.mean(x for x, _ in of_part):.1f} %, "
                     f"B {statistics.mean(y for _, y in of_part):.1f} %")
            if len(d) < 2:
                print(f"    {part}: {len(d)} pair of runs, {means}, B - A {statistics.mean(d):+.1f}")
                continue
            m, lo, hi, p = compare(d, rng)
            print(f"    {part}: {len(d)} pairs of runs, {means}, B - A {m:+.1f} [{lo:+.1f}, {hi:+.1f}], p {p:.2g}")


if __name__ == "__main__":
    main()
