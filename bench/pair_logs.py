#!/usr/bin/env python3
"""Pairs the runs of two experiment logs (`engram export` JSONL, optionally gzipped) by
(part, arm, run seed) and compares their final means (the mean of each run's final
evaluations): run k of a part and arm has the same seeds in every log of the same
experiment seed, so two engines' logs pair run for run.

    python3 bench/pair_logs.py A.jsonl.gz B.jsonl.gz                 # every arm both logs have
    python3 bench/pair_logs.py A.jsonl.gz B.jsonl.gz --arms transfer-3:prior-3,cold:prior-3

`--arms X:Y` pairs arm X of A with arm Y of B on the same part and seed. Prints B − A:
mean difference, bootstrap 95 % interval (4 000 resamples), two-sided paired sign-flip p
(20 000 random flips; "< 0.0001" when none reaches the observed sum), per arm and per part.
"""
import argparse
import gzip
import json
import random
import statistics


def final_means(path):
    """{(part, arm, seed): (final mean, infill)} of the log's finished runs."""
    opener = gzip.open if path.endswith(".gz") else open
    started, finished = {}, {}
    with opener(path, "rt") as f:
        for line in f:
            record = json.loads(line)
            kind, p = record.get("type"), record.get("payload", {})
            if kind == "run_started":
                started[p["run"]] = (p["object"], p.get("arm", ""), p["seed"], p.get("infill"))
            elif kind == "run_finished" and p.get("final_scores"):
                finished[p["run"]] = statistics.mean(p["final_scores"])
    return {started[r][:3]: (m, started[r][3]) for r, m in finished.items() if r in started}


def compare(d, rng):
    """Mean, bootstrap 95 % interval and sign-flip p of the paired differences `d`."""
    mean = statistics.mean(d)
    boot = sorted(statistics.mean(rng.choice(d) for _ in d) for _ in range(4000))
    observed, flips = abs(sum(d)), 20000
    hits = sum(abs(sum(x if rng.random() < 0.5 else -x for x in d)) >= observed - 1e-12 for _ in range(flips))
    return mean, boot[100], boot[3899], hits / flips


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--arms", help="comma-separated ARM_A:ARM_B pairs (default: each arm both logs have, with itself)")
    args = ap.parse_args()
    a, b = final_means(args.a), final_means(args.b)
    print("engines:", sorted({v[1] for v in a.values()}), "against", sorted({v[1] for v in b.values()}))
    if args.arms:
        pairs = [tuple(x.split(":", 1)) for x in args.arms.split(",")]
    else:
        pairs = [(arm, arm) for arm in sorted({k[1] for k in a} & {k[1] for k in b})]
    rng = random.Random(1)
    for arm_a, arm_b in pairs:
        rows = [(part, a[(part, arm_a, seed)][0], v) for (part, arm, seed), (v, _) in sorted(b.items())
                if arm == arm_b and (part, arm_a, seed) in a]
        if len(rows) < 2:
            print(f"{arm_b} - {arm_a}: fewer than 2 pairs")
            continue
        m, lo, hi, p = compare([y - x for _, x, y in rows], rng)
        shown = "< 0.0001" if p == 0 else f"{p:.2g}"
        print(f"B {arm_b} - A {arm_a}: {len(rows)} pairs, A {statistics.mean(x for _, x, _ in rows):.1f} %, "
              f"B {statistics.mean(y for _, _, y in rows):.1f} %, B - A {m:+.1f} [{lo:+.1f}, {hi:+.1f}], p {shown}")
        for part in sorted({r[0] for r in rows}):
            d = [y - x for q, x, y in rows if q == part]
            print(f"    {part}: {len(d)} pairs, {statistics.mean(d):+.1f}")


if __name__ == "__main__":
    main()
