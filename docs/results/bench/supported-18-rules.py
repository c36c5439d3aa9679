"""Rules for choosing between the box recommendation and a smooth model's, evaluated
offline on the stored runs (session 20, 2026-12-18; docs/optimiser.md, "The recommendation
a smooth model supports").

Every `engram:rec=box1` row of supported-18.jsonl.gz is a run of the previous default
(the box recommendation) that also logged, at its recommendation, both candidates (`ur`:
the run's own box point, `su`: the smooth model's) with their true regrets (`reg_r`,
`reg_s`), the 10 evaluated points nearest each (distance, observed value: `dr`, `ds`),
both models' posterior mean and sd at both points (`rr`, `rs`: the run's model at its
own and at the smooth point; `sr`, `ss`: the smooth model's), their median
nearest-neighbour correlations (`nn`, `snn`) and noise sds (`noise`, `snoise`). A rule
picks one of the two, so its regret on every run is known without running it.

    target/bench-venv/bin/python docs/results/bench/supported-18-rules.py [LO HI [RULE,...]]

prints, per noise level and function, the mean log2(rule's regret ÷ the box's) over seeds
LO..HI−1 (default 0 90), the Wilcoxon p and the seeds better:worse — the layout of
`bench/peers.py --paired-stat mean`.
"""
import collections
import gzip
import json
import math
import os
import sys

from scipy.stats import wilcoxon

HERE = os.path.dirname(os.path.abspath(__file__))
DIM = {"branin2": 2, "hartmann3": 3, "styblinski4": 4, "ackley5": 5, "hartmann6": 6, "levy8": 8, "success9": 9}


def near(d, k):
    """Mean observed value of the k evaluated points nearest a candidate."""
    return sum(p[1] for p in d[:k]) / min(k, len(d))


def kernel_mean(d, h):
    """Gaussian-weighted mean observed value around a candidate, bandwidth h."""
    w = [math.exp(-0.5 * (p[0] / h) ** 2) for p in d]
    return sum(wi * p[1] for wi, p in zip(w, d)) / sum(w) if sum(w) > 1e-300 else math.inf


def closer(rho):
    """The smooth point where its nearest evaluation is closer than rho × the box point's
    (rho = 0.5 is Engram's default, `Recommend::Supported`)."""
    return lambda f, dim: f["ds"][0][0] < rho * f["dr"][0][0]


RULES = {f"closer{rho}": closer(rho) for rho in (0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 1.0)}
RULES.update({
    "near3": lambda f, dim: near(f["ds"], 3) < near(f["dr"], 3),
    "near5": lambda f, dim: near(f["ds"], 5) < near(f["dr"], 5),
    "closer0.5|near3": lambda f, dim: closer(0.5)(f, dim) or near(f["ds"], 3) < near(f["dr"], 3),
    "closer&near3": lambda f, dim: closer(1.0)(f, dim) and near(f["ds"], 3) < near(f["dr"], 3),
    "smooth": lambda f, dim: True,
})
for h in (0.05, 0.1, 0.2):
    RULES[f"kernel{h}"] = (lambda h: lambda f, dim: kernel_mean(f["ds"], h * math.sqrt(dim))
                           < kernel_mean(f["dr"], h * math.sqrt(dim)))(h)
for c in (0.5, 1.0):
    # ... and the smooth point's nearest observation no worse than the box point's by c noise sds.
    RULES[f"closer0.5+y{c}"] = (lambda c: lambda f, dim: closer(0.5)(f, dim)
                                and f["ds"][0][1] <= f["dr"][0][1] + c * f["snoise"])(c)


def main():
    lo, hi = (int(sys.argv[1]), int(sys.argv[2])) if len(sys.argv) > 2 else (0, 90)
    names = sys.argv[3].split(",") if len(sys.argv) > 3 else list(RULES)
    rows = [json.loads(l) for l in gzip.open(os.path.join(HERE, "supported-18.jsonl.gz"), "rt")]
    rows = [r for r in rows if r["method"] == "engram:rec=box1" and lo <= r["seed"] < hi]
    cells = collections.defaultdict(list)
    for r in rows:
        cells[(r["noise"], r["function"])].append(r)
    for name in names:
        rule = RULES[name]
        print(f"## {name} (seeds {lo}–{hi - 1})\n")
        print("| noise | " + " | ".join(DIM) + " | mean |")
        print("|---" * (len(DIM) + 2) + "|")
        for noise in (0.01, 0.05, 0.2):
            out, means = [], []
            for fn, dim in DIM.items():
                logs = []
                for r in cells[(0.0 if fn == "success9" else noise, fn)]:
                    f = r["feat"]
                    v = f["reg_s"] if rule(f, dim) else f["reg_r"]
                    logs.append(math.log2(max(v, 1e-9) / max(f["reg_r"], 1e-9)))
                better = sum(q < -1e-9 for q in logs)
                worse = sum(q > 1e-9 for q in logs)
                p = wilcoxon(logs).pvalue if better + worse else 1.0
                m = sum(logs) / len(logs)
                means.append(m)
                out.append(f"{m:+.2f} ({p:.2g}) {better}:{worse}")
            print(f"| {noise:g} | " + " | ".join(out) + f" | {sum(means) / len(means):+.3f} |")
        print()


if __name__ == "__main__":
    main()
