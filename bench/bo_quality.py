#!/usr/bin/env python3
"""Engram's optimiser next to random search and scikit-optimize, at the paper's budget.

    python3 bench/bo_quality.py [--seeds 20]

Installs scikit-optimize into target/bench-venv (first run only), runs Engram's
`quality` example (Engram EQI + random search) and skopt's gp_minimize (GP + EI, LHS
initial design, Gaussian noise estimated) on the same three noisy problems with the same
budget: 18 initial + 50 infill evaluations; each method's recommendation is scored by its
true value. Engram and skopt both recommend the evaluated point with the best posterior
mean. Prints a markdown table of median simple regrets (lower is better).
"""
import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
VENV = os.path.join(ROOT, "target", "bench-venv")


def ensure_venv():
    python = os.path.join(VENV, "bin", "python")
    if not os.path.exists(python):
        subprocess.run([sys.executable, "-m", "venv", VENV], check=True)
        subprocess.run([python, "-m", "pip", "install", "-q", "scikit-optimize==0.10.2"], check=True)
    return python


# --- the problems, exactly as in actors/optimizer/examples/quality.rs (maximised) ---
def branin(u):
    x, y = -5 + 15 * u[0], 15 * u[1]
    b, c = 5.1 / (4 * math.pi ** 2), 5 / math.pi
    return -((y - b * x * x + c * x - 6) ** 2 + 10 * (1 - 1 / (8 * math.pi)) * math.cos(x) + 10)


A = [[10, 3, 17, 3.5, 1.7, 8], [0.05, 10, 17, 0.1, 8, 14], [3, 3.5, 1.7, 10, 17, 8], [17, 8, 0.05, 10, 0.1, 14]]
P = [[0.1312, 0.1696, 0.5569, 0.0124, 0.8283, 0.5886], [0.2329, 0.4135, 0.8307, 0.3736, 0.1004, 0.9991],
     [0.2348, 0.1451, 0.3522, 0.2883, 0.3047, 0.6650], [0.4047, 0.8828, 0.8732, 0.5743, 0.1091, 0.0381]]
ALPHA = [1.0, 1.2, 3.0, 3.2]


def hartmann6(x):
    return sum(ALPHA[i] * math.exp(-sum(A[i][j] * (x[j] - P[i][j]) ** 2 for j in range(6))) for i in range(4))


C9 = [0.30, 0.72, 0.55, 0.20, 0.81, 0.45, 0.62, 0.50, 0.35]
W9 = [8.0, 6.0, 4.0, 3.0, 2.0, 1.0, 0.5, 0.25, 0.1]


def success9(x):
    d = sum(W9[k] * (x[k] - C9[k]) ** 2 for k in range(9))
    return 0.95 * math.exp(-(d + 0.3 * (x[0] - C9[0]) * (x[1] - C9[1])))


PROBLEMS = {
    "branin": (2, branin, -0.397887357729738, lambda x, r: branin(x) + r.gauss(0, 1.0)),
    "hartmann6": (6, hartmann6, 3.32236801141551, lambda x, r: hartmann6(x) + r.gauss(0, 0.1)),
    "success9": (9, success9, 0.95, lambda x, r: sum(r.random() < success9(x) for _ in range(15)) / 15),
}


SKOPT_WORKER = r"""
import json, random, sys, time, warnings
import numpy as np
warnings.filterwarnings("ignore")
sys.path.insert(0, sys.argv[1])
from bo_quality import PROBLEMS
from skopt import gp_minimize
seeds = int(sys.argv[2])
for name, (dim, truth, best, observe) in PROBLEMS.items():
    for seed in range(seeds):
        rng = random.Random(1000 + seed)
        t = time.time()
        res = gp_minimize(lambda x: -observe(x, rng), [(0.0, 1.0)] * dim, n_calls=68,
                          n_initial_points=18, initial_point_generator="lhs", acq_func="EI",
                          noise="gaussian", random_state=seed)
        model = res.models[-1]
        xs = np.array(res.x_iters)
        mean = model.predict(res.space.transform(xs.tolist()))
        rec = xs[int(np.argmin(mean))]
        print(json.dumps({"function": name, "method": "skopt-gp-ei", "seed": seed,
                          "regret": best - truth(list(rec)), "seconds": time.time() - t}), flush=True)
"""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    args = ap.parse_args()
    rows = []
    t = time.time()
    out = subprocess.run(["cargo", "run", "-q", "--release", "-p", "engram-bo", "--example", "quality", "--",
                          str(args.seeds)], cwd=ROOT, check=True, capture_output=True, text=True).stdout
    rows += [json.loads(l) for l in out.splitlines() if l.strip()]
    print(f"engram + random: {time.time() - t:.0f} s", file=sys.stderr)
    python = ensure_venv()
    t = time.time()
    out = subprocess.run([python, "-c", SKOPT_WORKER, os.path.dirname(os.path.abspath(__file__)), str(args.seeds)],
                         check=True, capture_output=True, text=True).stdout
    rows += [json.loads(l) for l in out.splitlines() if l.strip()]
    print(f"skopt: {time.time() - t:.0f} s", file=sys.stderr)

    methods = ["engram-eqi", "skopt-gp-ei", "random"]
    print(f"median simple regret over {args.seeds} seeds (quartiles in brackets), budget 18 + 50")
    print("| function | " + " | ".join(methods) + " |")
    print("|---|" + "---|" * len(methods))
    for name in PROBLEMS:
        cells = []
        for m in methods:
            r = sorted(x["regret"] for x in rows if x["function"] == name and x["method"] == m)
            if not r:
                cells.append("-")
                continue
            q = statistics.quantiles(r, n=4) if len(r) > 1 else [r[0]] * 3
            cells.append(f"{statistics.median(r):.3g} [{q[0]:.3g}, {q[2]:.3g}]")
        print(f"| {name} | " + " | ".join(cells) + " |")
    for m in methods:
        s = [x["seconds"] for x in rows if x["method"] == m]
        if s and m != "random":
            print(f"{m}: median {statistics.median(s):.2f} s per 68-evaluation run", file=sys.stderr)


if __name__ == "__main__":
    main()
