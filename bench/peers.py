#!/usr/bin/env python3
"""Engram's optimiser side by side with the established BO libraries, on the same work.

    python3 bench/peers.py [--noise 0.05] [--seeds 10] [--methods engram,botorch,...] [--jobs 1]

First run: makes the venv target/bench-venv and installs the pinned peers into it (about
6 GB with torch, ~1–2 min here). Every run of (function, noise, method, seed) appends one
JSON line to target/bench-peers/results.jsonl and is skipped when already there, so an
interrupted benchmark resumes; `--table` only prints the tables of what is stored.

Protocol, the same for every method: minimise a function of the unit cube at the paper's
budget (18 initial points by the method's own design, then 50 proposals; the 12 final
evaluations of the paper only re-score the recommendation, so they are not spent here);
Gaussian noise of sd = NOISE × (the function's range over the box) on every observation,
except `success9`, a binomial success rate over 15 trials like a grasp score, whose noise
is its own; the regret is the TRUE value at the method's recommendation minus the true
minimum. Recommendation: the evaluated point with the best posterior mean under the
method's final model, where it has one (BoTorch, botorch-rust, HEBO, scikit-optimize,
bayes_opt, and Engram's `engram:rec=evaluated`, `engram-eqi`, `engram-paper`); Optuna and
random search recommend their best observation; Engram's default searches its final
model's mean + 1 sd over the whole box from that point (its own rule, `rec=box1`). Time: CPU seconds per proposal
(process time of the method's own process, model fit and acquisition included: the
peers' median over their proposals, Engram's whole process over its 50 proposals), one
thread per method (torch and the BLAS libraries are limited to one).

Counts: where the value is a success rate (`success9`, the cell), Engram is told the
attempts and successes behind it, as the cell's evaluator reports them (its default
engine models their binomial noise; `engram:noise=prior` ignores them); the peers are
told the value only, and `botorch+counts` / `botorch_rs+counts` are BoTorch and
botorch-rust given the same counts as a known noise variance (`train_Yvar`).
`botorch+warp` is BoTorch with its learned input warping (`Warp`, a Kumaraswamy CDF per
input).

Diagnostics: `--trace` stores in each new run's row every observed point's true regret and
its coordinates on a bound of the box; `--table --bounds` tabulates them (points and
recommendations on a bound, the recommendation's regret against the best evaluated one's).
"""
import argparse
import functools
import gzip
import json
import math
import os
import statistics
import subprocess
import sys
import time
import zlib
from concurrent.futures import ProcessPoolExecutor

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
VENV = os.path.join(ROOT, "target", "bench-venv")
OUT = os.path.join(ROOT, "target", "bench-peers")
PINS = ["bayesian-optimization==3.4.0", "scikit-optimize==0.10.2", "optuna==5.1.0", "botorch==0.18.1",
        "greenlet==3.5.6", "botorch-rust==0.3.0", "scipy"]
# HEBO pins numpy < 1.25, which the others cannot share: it gets a venv of its own and is
# driven through the same line protocol as Engram (`peers.py --worker hebo DIM SEED`).
VENV_HEBO = os.path.join(ROOT, "target", "bench-venv-hebo")
# numpy 1.24 with wheels of scikit-learn, pandas and scipy that still build against it
# (without them pip compiles an old scikit-learn from source, which fails on Python 3.11).
PINS_HEBO = ["HEBO==0.3.6", "numpy==1.24.4", "scikit-learn==1.3.2", "pandas==2.0.3", "scipy==1.11.4"]
N_INIT, N_INFILL = 18, 50
# Which build of Engram a row came from (the commit, "+dirty" with local changes).
ENGINE = (subprocess.run(["git", "-C", ROOT, "describe", "--always", "--dirty=+dirty"], capture_output=True,
                         text=True).stdout.strip() or "unknown")
PINS_BY_NAME = {"bayes_opt": PINS[0], "skopt": PINS[1], "optuna": PINS[2], "botorch": PINS[3],
                "botorch_rs": PINS[5], "hebo": PINS_HEBO[0]}
# HEBO is opt-in (`--methods …,hebo`): one run at the paper's budget takes over 10 minutes here.
METHODS = ["engram", "engram:rec=evaluated", "engram-eqi", "engram-paper", "botorch", "botorch_rs", "bayes_opt",
           "skopt", "optuna", "random"]


def ensure_venv(venv=VENV, pins=PINS):
    python = os.path.join(venv, "bin", "python")
    stamp = os.path.join(venv, "pins.txt")
    if not os.path.exists(python):
        subprocess.run([sys.executable, "-m", "venv", venv], check=True)
    if not os.path.exists(stamp) or open(stamp).read() != "\n".join(pins):
        subprocess.run([python, "-m", "pip", "install", "-q", "--prefer-binary", *pins], check=True)
        open(stamp, "w").write("\n".join(pins))
    return python


# ---------------------------------------------------------------- the functions (minimised)
def branin(u):
    x, y = -5 + 15 * u[0], 15 * u[1]
    b, c = 5.1 / (4 * math.pi ** 2), 5 / math.pi
    return (y - b * x * x + c * x - 6) ** 2 + 10 * (1 - 1 / (8 * math.pi)) * math.cos(x) + 10


H3A = [[3.0, 10, 30], [0.1, 10, 35], [3.0, 10, 30], [0.1, 10, 35]]
H3P = [[0.3689, 0.1170, 0.2673], [0.4699, 0.4387, 0.7470], [0.1091, 0.8732, 0.5547], [0.03815, 0.5743, 0.8828]]
H6A = [[10, 3, 17, 3.5, 1.7, 8], [0.05, 10, 17, 0.1, 8, 14], [3, 3.5, 1.7, 10, 17, 8], [17, 8, 0.05, 10, 0.1, 14]]
H6P = [[0.1312, 0.1696, 0.5569, 0.0124, 0.8283, 0.5886], [0.2329, 0.4135, 0.8307, 0.3736, 0.1004, 0.9991],
       [0.2348, 0.1451, 0.3522, 0.2883, 0.3047, 0.6650], [0.4047, 0.8828, 0.8732, 0.5743, 0.1091, 0.0381]]
HALPHA = [1.0, 1.2, 3.0, 3.2]


def hartmann(a, p):
    return lambda x: -sum(HALPHA[i] * math.exp(-sum(a[i][j] * (x[j] - p[i][j]) ** 2 for j in range(len(x))))
                          for i in range(4))


def styblinski_tang(u):
    x = [-5 + 10 * v for v in u]
    return 0.5 * sum(v ** 4 - 16 * v ** 2 + 5 * v for v in x)


def ackley(u):
    x = [-32.768 + 65.536 * v for v in u]
    d = len(x)
    return (-20 * math.exp(-0.2 * math.sqrt(sum(v * v for v in x) / d))
            - math.exp(sum(math.cos(2 * math.pi * v) for v in x) / d) + 20 + math.e)


def levy(u):
    w = [1 + (-10 + 20 * v - 1) / 4 for v in u]
    s = math.sin(math.pi * w[0]) ** 2 + (w[-1] - 1) ** 2 * (1 + math.sin(2 * math.pi * w[-1]) ** 2)
    s += sum((v - 1) ** 2 * (1 + 10 * math.sin(math.pi * v + 1) ** 2) for v in w[:-1])
    return s


S9C = [0.30, 0.72, 0.55, 0.20, 0.81, 0.45, 0.62, 0.50, 0.35]
S9W = [8.0, 6.0, 4.0, 3.0, 2.0, 1.0, 0.5, 0.25, 0.1]


def success9_p(x):
    d = sum(S9W[k] * (x[k] - S9C[k]) ** 2 for k in range(9))
    return 0.95 * math.exp(-(d + 0.3 * (x[0] - S9C[0]) * (x[1] - S9C[1])))


# name -> (dim, f (true, minimised), f_min, range over the box for the noise, binomial?)
# Ranges: max − min of the function over 20 000 uniform points (seed 0) and its minimum.
FUNCTIONS = {
    "branin2": (2, branin, 0.397887357729738, None, False),
    "hartmann3": (3, hartmann(H3A, H3P), -3.86278214782076, None, False),
    "styblinski4": (4, styblinski_tang, -39.16616570377142 * 4, None, False),
    "ackley5": (5, ackley, 0.0, None, False),
    "hartmann6": (6, hartmann(H6A, H6P), -3.32236801141551, None, False),
    "levy8": (8, levy, 0.0, None, False),
    "success9": (9, lambda x: -success9_p(x), -0.95, None, True),
}

# Hartmann-6 on a box whose first side ends at the optimum's first coordinate (0.20169):
# its optimum lies on a bound, where none of the seven above has one — the check for any
# change that keeps a method off the bounds. Not in the default set of functions.
H6_OPT_X0 = 0.20169
FUNCTIONS["hartmann6edge"] = (6, lambda u: FUNCTIONS["hartmann6"][1]([H6_OPT_X0 * u[0], *u[1:]]),
                              -3.32236801141551, None, False)
# Styblinski-Tang-4 with its first side cut at x0 = -2 (instead of -5), short of the
# optimum's -2.9035: the constrained optimum lies on that bound where the function's
# slope is not zero (18.5 per unit of x0), unlike hartmann6edge's, whose bound passes
# through the unconstrained optimum. What a rule that keeps a point off the bounds costs
# shows here first.
STYB_EDGE_LOW = -2.0
FUNCTIONS["styblinski4edge"] = (
    4, lambda u: styblinski_tang([(STYB_EDGE_LOW + 7.0 * u[0] + 5.0) / 10.0, *u[1:]]),
    0.5 * (STYB_EDGE_LOW ** 4 - 16 * STYB_EDGE_LOW ** 2 + 5 * STYB_EDGE_LOW) - 39.16616570377142 * 3,
    None, False)
OPTIONAL_FUNCTIONS = {"hartmann6edge", "styblinski4edge"}


# The simulated cell: tuning the 9-parameter grasp pipeline for one part, each
# evaluation 15 grasps on a fresh heap (`engram sim evaluator`); the recommendation is
# then scored on the same TEST_HEAPS fresh heaps × 15 grasps for every method. The value
# minimised is −(success rate); the regret is 1 − the recommendation's test success rate.
CELL_PARTS = ["peg", "hex-nut", "l-bracket"]
TEST_HEAPS = 8
for _part in CELL_PARTS:
    FUNCTIONS[f"cell:{_part}"] = (9, None, -1.0, None, True)


@functools.lru_cache(maxsize=None)
def cell_space():
    out = subprocess.run([os.path.join(ROOT, "target", "release", "engram"), "sim", "params", "--toml"],
                         check=True, capture_output=True, text=True).stdout
    lows = [float(l.split("=")[1]) for l in out.splitlines() if l.startswith("low")]
    highs = [float(l.split("=")[1]) for l in out.splitlines() if l.startswith("high")]
    assert len(lows) == len(highs) == 9, out
    return lows, highs


class Cell:
    """A running `engram sim evaluator` for one part and heap seed."""

    def __init__(self, part, seed):
        exe = os.path.join(ROOT, "target", "release", "engram")
        self.p = subprocess.Popen([exe, "sim", "evaluator", "--part", part, "--seed", str(seed)],
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1)
        self.trial = 0

    def success(self, unit):
        return self.counted_success(unit)[0]

    def counted_success(self, unit):
        """The success rate of one trial, with its (attempts, successes)."""
        lows, highs = cell_space()
        params = [lo + (hi - lo) * min(1.0, max(0.0, float(u))) for u, lo, hi in zip(unit, lows, highs)]
        self.p.stdin.write(json.dumps({"trial": self.trial, "params": params}) + "\n")
        self.p.stdin.flush()
        self.trial += 1
        reply = json.loads(self.p.stdout.readline())
        if "score" not in reply:
            raise RuntimeError(f"the cell refused a trial: {reply}")
        return reply["score"] / 100.0, (reply["attempts"], reply["successes"])

    def close(self):
        self.p.stdin.close()
        self.p.wait()


class CellProblem:
    """The cell as a benchmark problem, with the interface of `Problem`."""

    def __init__(self, name, seed):
        self.name, self.noise, self.dim, self.binomial, self.sd = name, 0.0, 9, True, 0.0
        self.part = name.split(":", 1)[1]
        self.cell = Cell(self.part, 1000 + seed)
        self.seen = []  # every point observed, in order (the trace's source)

    def observe(self, x):
        return self.observe_counted(x)[0]

    def observe_counted(self, x):
        self.seen.append([min(1.0, max(0.0, float(v))) for v in x])
        rate, counts = self.cell.counted_success(x)
        return -rate, counts

    def regret(self, x):
        self.cell.close()
        test = Cell(self.part, 777_000)  # the same fresh heaps for every method and seed
        scores = [test.success(x) for _ in range(TEST_HEAPS)]
        test.close()
        return 1.0 - sum(scores) / len(scores)


@functools.lru_cache(maxsize=None)
def function_range(name):
    import random
    dim, f, fmin, _, _ = FUNCTIONS[name]
    r = random.Random(0)
    vals = [f([r.random() for _ in range(dim)]) for _ in range(20000)]
    return max(vals) - min(min(vals), fmin)


class Problem:
    """One noisy problem: evaluates with a noise stream private to (function, noise, seed)."""

    def __init__(self, name, noise, seed):
        import random
        self.name, self.noise = name, noise
        self.dim, self.f, self.fmin, _, self.binomial = FUNCTIONS[name]
        self.sd = 0.0 if self.binomial else noise * function_range(name)
        self.rng = random.Random(zlib.crc32(f"{name}/{noise:.6f}/{seed}".encode()))
        self.seen = []  # every point observed, in order (the trace's source)

    def observe(self, x):
        return self.observe_counted(x)[0]

    def observe_counted(self, x):
        """The observed value, with (attempts, successes) when it is a success rate."""
        x = [min(1.0, max(0.0, float(v))) for v in x]
        self.seen.append(x)
        if self.binomial:
            p = -self.f(x)
            successes = sum(self.rng.random() < p for _ in range(15))
            return -successes / 15, (15, successes)
        return self.f(x) + self.rng.gauss(0, self.sd), None

    def regret(self, x):
        return self.f([min(1.0, max(0.0, float(v))) for v in x]) - self.fmin


# ---------------------------------------------------------------- the methods
ENGRAM_EXE = os.path.join(ROOT, "target", "release", "examples", "ask_tell")


def run_engram(problem, seed, variant):
    exe = os.environ.get("ENGRAM_ASK_TELL", ENGRAM_EXE)
    return run_line_protocol([exe, str(problem.dim), str(seed), variant], problem, counted=True)


def run_hebo(problem, seed):
    python = os.path.join(VENV_HEBO, "bin", "python")
    return run_line_protocol([python, os.path.abspath(__file__), "--worker", "hebo", str(problem.dim), str(seed)],
                             problem)


def run_line_protocol(command, problem, counted=False):
    """Drives a method in its own process: it prints `x v1 … vd`, gets the observed value
    back (`counted`: followed by `ATTEMPTS SUCCESSES` where it is a success rate), and
    ends with `rec v1 … vd`, its recommendation."""
    p = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1)
    while True:
        line = p.stdout.readline().split()
        if not line:
            raise RuntimeError(f"{os.path.basename(command[0])} exited early: {p.wait()}")
        x = [float(v) for v in line[1:]]
        if line[0] == "rec":
            # A method may report its own CPU per proposal (HEBO: without Python's start-up).
            told = p.stdout.readline().split()
            p.stdout.close()
            p.stdin.close()
            # Otherwise the CPU time of the whole process (design, 50 proposals, the final
            # model), per proposal: comparable with the peers' process time.
            _, status, usage = os.wait4(p.pid, 0)
            p.returncode = os.waitstatus_to_exitcode(status)
            if told[:1] == ["cpu"]:
                return x, float(told[1])
            return x, (usage.ru_utime + usage.ru_stime) / N_INFILL
        value, counts = problem.observe_counted(x)
        told = f"{value!r} {counts[0]} {counts[1]}" if counted and counts else repr(value)
        p.stdin.write(told + "\n")
        p.stdin.flush()


def run_random(problem, seed):
    import random
    r = random.Random(seed)
    best = None
    for _ in range(N_INIT + N_INFILL):
        x = [r.random() for _ in range(problem.dim)]
        y = problem.observe(x)
        if best is None or y < best[0]:
            best = (y, x)
    return best[1], 0.0


def run_skopt(problem, seed):
    import numpy as np
    from skopt import Optimizer
    from skopt.utils import cook_estimator
    space = [(0.0, 1.0)] * problem.dim
    est = cook_estimator("GP", space=space, random_state=seed, noise="gaussian")
    opt = Optimizer(space, base_estimator=est, n_initial_points=N_INIT, initial_point_generator="lhs",
                    acq_func="EI", random_state=seed)
    cpu = []
    for i in range(N_INIT + N_INFILL):
        t = time.process_time()
        x = opt.ask()
        y = problem.observe(x)
        opt.tell(x, y)  # skopt refits its model here
        if i >= N_INIT - 1:
            cpu.append(time.process_time() - t)
    xs = np.array(opt.Xi)
    mean = opt.models[-1].predict(opt.space.transform(xs.tolist()))
    return list(xs[int(np.argmin(mean))]), statistics.median(cpu)


def run_bayes_opt(problem, seed):
    import numpy as np
    from bayes_opt import BayesianOptimization
    bounds = {f"x{k}": (0.0, 1.0) for k in range(problem.dim)}
    opt = BayesianOptimization(f=None, pbounds=bounds, random_state=seed, verbose=0,
                               allow_duplicate_points=True)
    r = np.random.RandomState(seed)
    cpu = []
    for i in range(N_INIT + N_INFILL):
        t = time.process_time()
        if i < N_INIT:
            params = {k: float(r.uniform()) for k in bounds}
        else:
            params = opt.suggest()
            cpu.append(time.process_time() - t)
        x = [params[f"x{k}"] for k in range(problem.dim)]
        t = time.process_time()
        opt.register(params=params, target=-problem.observe(x))
        if i >= N_INIT:
            cpu[-1] += time.process_time() - t
    xs = opt.space.params
    mean = opt.predict([dict(zip(opt.space.keys, row)) for row in xs], fit_gp=True)
    return list(xs[int(np.argmax(mean))]), statistics.median(cpu)


def run_optuna(problem, seed):
    import optuna
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.GPSampler(seed=seed, n_startup_trials=N_INIT)
    study = optuna.create_study(sampler=sampler)
    cpu = []
    for i in range(N_INIT + N_INFILL):
        t = time.process_time()
        trial = study.ask()
        x = [trial.suggest_float(f"x{k}", 0.0, 1.0) for k in range(problem.dim)]
        study.tell(trial, problem.observe(x))
        if i >= N_INIT:
            cpu.append(time.process_time() - t)
    best = study.best_trial.params
    return [best[f"x{k}"] for k in range(problem.dim)], statistics.median(cpu)


def run_botorch(problem, seed, counted=False, warped=False):
    """BoTorch's loop; `warped`: with BoTorch's learned input warping (a Kumaraswamy CDF per
    input, `Warp` with its documented LogNormal(0, 0.75^½) priors on both concentrations)."""
    from botorch.acquisition.logei import qLogNoisyExpectedImprovement
    from botorch.fit import fit_gpytorch_mll
    from botorch.models import SingleTaskGP
    from botorch.models.transforms import Standardize
    from botorch.optim import optimize_acqf
    from botorch.utils.sampling import draw_sobol_samples
    from gpytorch.mlls import ExactMarginalLogLikelihood
    warp = None
    if warped:
        from botorch.models.transforms.input import Warp
        from gpytorch.priors import LogNormalPrior

        def warp(d):
            return Warp(d=d, indices=list(range(d)), concentration1_prior=LogNormalPrior(0.0, 0.75 ** 0.5),
                        concentration0_prior=LogNormalPrior(0.0, 0.75 ** 0.5))
    return botorch_loop(problem, seed, qLogNoisyExpectedImprovement, fit_gpytorch_mll, SingleTaskGP, Standardize,
                        optimize_acqf, draw_sobol_samples, ExactMarginalLogLikelihood, counted, warp)


def run_botorch_rs(problem, seed, counted=False):
    """botorch-rust: BoTorch's API in Rust (`botorch_rs`), the same loop as `run_botorch`."""
    from botorch_rs.acquisition import qLogNoisyExpectedImprovement
    from botorch_rs.fit import fit_gpytorch_mll
    from botorch_rs.mlls import ExactMarginalLogLikelihood
    from botorch_rs.models import SingleTaskGP
    from botorch_rs.models.transforms import Standardize
    from botorch_rs.optim import optimize_acqf
    from botorch_rs.utils.sampling import draw_sobol_samples
    return botorch_loop(problem, seed, qLogNoisyExpectedImprovement, fit_gpytorch_mll, SingleTaskGP, Standardize,
                        optimize_acqf, draw_sobol_samples, ExactMarginalLogLikelihood, counted)


def botorch_loop(problem, seed, qLogNoisyExpectedImprovement, fit_gpytorch_mll, SingleTaskGP, Standardize,
                 optimize_acqf, draw_sobol_samples, ExactMarginalLogLikelihood, counted=False, warp=None):
    """BoTorch's loop; `counted`: a success rate's model is given its known noise
    (`train_Yvar` = p̂(1 − p̂)/attempts, p̂ = (s + ½)/(attempts + 1), Engram's estimate),
    what a BoTorch user told the counts would do."""
    import torch
    torch.manual_seed(seed)
    dtype = torch.double
    bounds = torch.stack([torch.zeros(problem.dim, dtype=dtype), torch.ones(problem.dim, dtype=dtype)])
    X = draw_sobol_samples(bounds, n=N_INIT, q=1, seed=seed).squeeze(1)
    Yvar = []

    def observe(x):
        value, counts = problem.observe_counted(x)
        if counted:
            if not counts:
                raise ValueError(f"{problem.name} reports no counts")
            a, s = counts
            p = (s + 0.5) / (a + 1)
            Yvar.append([p * (1 - p) / a])
        return -value  # BoTorch maximises

    Y = torch.tensor([[observe(x.tolist())] for x in X], dtype=dtype)

    def fit(X, Y):
        extra = {"train_Yvar": torch.tensor(Yvar, dtype=dtype)} if counted else {}
        if warp is not None:
            extra["input_transform"] = warp(X.shape[-1])
        model = SingleTaskGP(X, Y, outcome_transform=Standardize(m=1), **extra)
        fit_gpytorch_mll(ExactMarginalLogLikelihood(model.likelihood, model))
        return model

    cpu = []
    for _ in range(N_INFILL):
        t = time.process_time()
        model = fit(X, Y)
        acq = qLogNoisyExpectedImprovement(model, X_baseline=X, prune_baseline=True)
        cand, _ = optimize_acqf(acq, bounds=bounds, q=1, num_restarts=10, raw_samples=512)
        cpu.append(time.process_time() - t)
        y = observe(cand[0].tolist())
        X = torch.cat([X, cand])
        Y = torch.cat([Y, torch.tensor([[y]], dtype=dtype)])
    model = fit(X, Y)
    with torch.no_grad():
        mean = model.posterior(X).mean.squeeze(-1)
    return X[int(torch.argmax(mean))].tolist(), statistics.median(cpu)


def hebo_worker(dim, seed):
    """HEBO as a line-protocol process (run in HEBO's venv): its defaults (GP with input
    and output warping, the MACE acquisition), `rand_sample` = the 18 initial points; the
    recommendation is the evaluated point with the best mean of the model HEBO's `suggest`
    would fit (the same data transforms), and the last line reports its CPU per proposal."""
    import numpy as np
    import torch
    from hebo.design_space.design_space import DesignSpace
    from hebo.models.model_factory import get_model
    from hebo.optimizers.hebo import HEBO
    from sklearn.preprocessing import power_transform
    torch.set_num_threads(1)
    np.random.seed(seed)
    torch.manual_seed(seed)
    space = DesignSpace().parse([{"name": f"x{k}", "type": "num", "lb": 0.0, "ub": 1.0} for k in range(dim)])
    opt = HEBO(space, rand_sample=N_INIT, scramble_seed=seed)
    cpu = []
    for i in range(N_INIT + N_INFILL):
        t = time.process_time()
        rec = opt.suggest(n_suggestions=1)
        if i >= N_INIT:
            cpu.append(time.process_time() - t)
        x = [min(1.0, max(0.0, float(rec[f"x{k}"].iloc[0]))) for k in range(dim)]
        print("x " + " ".join(repr(v) for v in x), flush=True)
        y = float(sys.stdin.readline())
        t = time.process_time()
        opt.observe(rec, np.array([[y]]))
        if i >= N_INIT:
            cpu[-1] += time.process_time() - t
    X, Xe = opt.space.transform(opt.X)
    y = opt.y / opt.y.std() if opt.y.std() > 0 else opt.y
    y = torch.FloatTensor(power_transform(y, method="yeo-johnson" if opt.y.min() <= 0 else "box-cox"))
    model = get_model(opt.model_name, opt.space.num_numeric, opt.space.num_categorical, 1, **opt.model_config)
    model.fit(X, Xe, y)
    with torch.no_grad():
        mean, _ = model.predict(X, Xe)
    best = opt.X.iloc[int(torch.argmin(mean[:, 0]))]
    print("rec " + " ".join(repr(float(best[f"x{k}"])) for k in range(dim)), flush=True)
    print(f"cpu {statistics.median(cpu)!r}", flush=True)


def one(job):
    """One run; a method that fails is recorded as such, and the benchmark goes on."""
    try:
        return run_one(job)
    except Exception as e:  # noqa: BLE001 - any library's failure is a result to record
        name, noise, method, seed = job
        return {"function": name, "noise": noise, "method": method, "seed": seed, "regret": None,
                "error": f"{type(e).__name__}: {e}", "engine": ENGINE}


# A peer's variants, `PEER+VARIANT`, and the keyword of its `run_PEER` that turns each on:
# `+counts` tells a success rate's counts as a known noise variance, `+warp` (BoTorch only)
# learns an input warping.
PEER_VARIANTS = {"counts": "counted", "warp": "warped"}


def run_one(job):
    name, noise, method, seed = job
    import warnings
    warnings.filterwarnings("ignore")
    try:
        import torch
        torch.set_num_threads(1)
    except ImportError:
        pass
    problem = CellProblem(name, seed) if name.startswith("cell:") else Problem(name, noise, seed)
    t = time.time()
    if method == "engram":
        x, cpu = run_engram(problem, seed, "default")
    elif method == "engram-paper":
        x, cpu = run_engram(problem, seed, "paper")
    elif method == "engram-eqi":  # the paper's criterion on Engram's engine (its default before)
        x, cpu = run_engram(problem, seed, "eqi")
    elif method.startswith("engram:"):  # an ablation: engram:KNOB;KNOB (see ask_tell.rs)
        x, cpu = run_engram(problem, seed, method.split(":", 1)[1].replace(";", ","))
    else:  # a peer, with its variants: botorch+counts, botorch+warp, …
        peer, *variants = method.split("+")
        x, cpu = globals()["run_" + peer](problem, seed, **{PEER_VARIANTS[v]: True for v in variants})
    row = {"function": name, "noise": noise, "method": method, "seed": seed,
           "regret": problem.regret(x), "cpu_per_proposal": cpu, "wall": time.time() - t,
           "engine": ENGINE if method.startswith("engram") else PINS_BY_NAME.get(method.split("+")[0], "")}
    if os.environ.get("PEERS_TRACE"):
        row["trace"] = trace_of(problem, x)
    return row


def on_bound(x):
    """How many coordinates of `x` lie on a bound of the unit cube (within 10⁻³)."""
    return sum(min(v, 1.0 - v) < 1e-3 for v in x)


def trace_of(problem, rec):
    """What `--trace` adds to a run's row: the true regret of every point observed (not on
    the cell, where a regret costs 8 test heaps) and how many of its coordinates lie on a
    bound, and the recommendation's coordinates on a bound."""
    cell = isinstance(problem, CellProblem)
    return {"regrets": None if cell else [round(problem.regret(x), 9) for x in problem.seen],
            "on_bound": [on_bound(x) for x in problem.seen],
            "rec_on_bound": on_bound([min(1.0, max(0.0, float(v))) for v in rec])}


def bounds_table(rows, noise, methods, functions):
    """From traced rows: how often the infill points and the recommendation lie on a bound of
    the box, and the regret of the recommendation against that of the run's best evaluated
    point (which no method can know, but which says whether the search or the recommendation
    lost the regret)."""
    out = [f"traced runs at {noise:.0%} noise: infill points with a coordinate on a bound (share of all "
           "coordinates); median regret of the recommendation / of the best evaluated point; "
           "recommendations on a bound: count, median regret, against those inside", "",
           "| function | method | runs | infill points on a bound | recommendation / best evaluated | "
           "recommendations on a bound | inside |", "|---|---|---|---|---|---|---|"]
    for name in functions:
        nz = 0.0 if FUNCTIONS[name][4] else noise
        dim = FUNCTIONS[name][0]
        for m in methods:
            r = [x for x in rows if x["function"] == name and x["method"] == m and x["noise"] == nz and "trace" in x]
            if not r:
                continue
            infill = [k for x in r for k in x["trace"]["on_bound"][N_INIT:N_INIT + N_INFILL]]
            best = (f'{statistics.median(min(x["trace"]["regrets"][:N_INIT + N_INFILL]) for x in r):.3g}'
                    if all(x["trace"]["regrets"] for x in r) else "–")
            on = [x["regret"] for x in r if x["trace"]["rec_on_bound"]]
            inside = [x["regret"] for x in r if not x["trace"]["rec_on_bound"]]
            med = lambda v: f"{statistics.median(v):.3g}" if v else "–"  # noqa: E731
            out.append(f"| {name} | {m} | {len(r)} | {sum(k > 0 for k in infill) / len(infill):.0%} "
                       f"({sum(infill) / (len(infill) * dim):.0%}) | "
                       f"{statistics.median(x['regret'] for x in r):.3g} / {best} | {len(on)}: {med(on)} | "
                       f"{len(inside)}: {med(inside)} |")
    return "\n".join(out)


def regrets(rows, name, noise, method):
    noise = 0.0 if FUNCTIONS[name][4] else noise
    return [x["regret"] for x in rows if x["function"] == name and x["method"] == method and x["noise"] == noise]


def versus_best_peer(rows, name, noise, methods):
    """Engram's median regret over the best peer's (below 1: Engram ahead), with a two-sided
    Mann-Whitney p-value (the runs of two methods share seeds, not trajectories)."""
    mine = regrets(rows, name, noise, "engram")
    peers = [(statistics.median(r), m) for m in methods if not m.startswith("engram") and m != "random"
             for r in [regrets(rows, name, noise, m)] if len(r) >= 3]
    if len(mine) < 3 or not peers:
        return "–"
    best, who = min(peers)
    try:
        from scipy.stats import mannwhitneyu
        p = f"{mannwhitneyu(mine, regrets(rows, name, noise, who)).pvalue:.2f}"
    except ImportError:
        p = "n/a"
    return f"{statistics.median(mine) / best:.2f} vs {who} (p {p})"


def paired_table(rows, noise, base, methods, functions, stat="median"):
    """Each method against `base` on the same seeds (Engram's variants share the design
    and the noise stream of a seed): median (or mean) log2 of the regret ratio, Wilcoxon p.
    The mean, with the counts of seeds better and worse, is the informative one for a
    variant that changes few seeds (the median is then 0)."""
    from scipy.stats import wilcoxon
    present = [f for f in functions if any(x["function"] == f for x in rows)]
    counts = ", then seeds better:worse" if stat == "mean" else ""
    out = [f"{stat} log2(regret ÷ {base}'s) over paired seeds at {noise:.0%} noise, Wilcoxon p in "
           f"brackets{counts}; negative: better than the base", "",
           "| variant | " + " | ".join(present) + " | mean |", "|---|" + "---|" * (len(present) + 1)]
    for m in methods:
        if m == base:
            continue
        cells, means = [], []
        for name in present:
            nz = 0.0 if FUNCTIONS[name][4] else noise
            a = {x["seed"]: x["regret"] for x in rows if x["function"] == name and x["method"] == m and x["noise"] == nz}
            b = {x["seed"]: x["regret"] for x in rows if x["function"] == name and x["method"] == base and x["noise"] == nz}
            d = [math.log2(max(a[k], 1e-12) / max(b[k], 1e-12)) for k in sorted(a.keys() & b.keys())]
            if len(d) < 5:
                cells.append("–")
                continue
            p = wilcoxon(d).pvalue if any(d) else 1.0
            if stat == "mean":
                better, worse = sum(v < 0 for v in d), sum(v > 0 for v in d)
                cells.append(f"{statistics.mean(d):+.2f} ({p:.2g}) {better}:{worse}")
            else:
                cells.append(f"{statistics.median(d):+.2f} ({p:.2g})")
            means.append(statistics.mean(d))
        if means:  # a variant not run at this noise gets no row
            out.append(f"| {m} | " + " | ".join(cells) + f" | {statistics.mean(means):+.2f} |")
    return "\n".join(out)


def table(rows, noise, methods, functions):
    if all(f.startswith("cell:") for f in functions):
        what = (f"median regret = 1 − the recommendation's success rate on {TEST_HEAPS} common fresh heaps × "
                f"15 grasps [quartiles]")
    else:
        what = f"median regret [quartiles] at {noise:.0%} noise of the range (success9: binomial, 15 trials)"
    out = [f"{what}, budget {N_INIT} + {N_INFILL}; seeds per cell in parentheses",
           "", "| function | " + " | ".join(methods) + " | engram ÷ best peer (p) |",
           "|---|" + "---|" * (len(methods) + 1)]
    for name in [f for f in functions if any(x["function"] == f for x in rows)]:
        cells = []
        for m in methods:
            r = sorted(x["regret"] for x in rows if x["function"] == name and x["method"] == m
                       and x["noise"] == (0.0 if FUNCTIONS[name][4] else noise))
            if not r:
                cells.append("–")
                continue
            q = statistics.quantiles(r, n=4, method="inclusive") if len(r) > 1 else [r[0]] * 3
            cells.append(f"{statistics.median(r):.3g} [{q[0]:.3g}, {q[2]:.3g}] ({len(r)})")
        out.append(f"| {name} | " + " | ".join(cells) + " | " + versus_best_peer(rows, name, noise, methods) + " |")
    cpu = []
    for m in methods:
        # Rows measured outside the harness (a working-tree variant's) may carry no time.
        s = [x["cpu_per_proposal"] for x in rows if x["method"] == m and x.get("cpu_per_proposal") is not None
             and x["function"] in functions and x["noise"] in (noise, 0.0)]
        cpu.append(f"{statistics.median(s) * 1e3:.3g} ms" if s and m != "random" else "–")
    out.append("| CPU per proposal (median over runs) | " + " | ".join(cpu) + " | |")
    return "\n".join(out)


def main():
    if sys.argv[1:2] == ["--worker"]:  # a method in its own venv, driven by run_line_protocol
        _, _, method, dim, seed = sys.argv
        return {"hebo": hebo_worker}[method](int(dim), int(seed))
    for var in ["OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"]:
        os.environ.setdefault(var, "1")  # one thread per method, like Engram
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--noise", default="0.05", help="comma-separated noise levels (fractions of the range)")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--functions", default=",".join(f for f in FUNCTIONS
                                                    if not f.startswith("cell:") and f not in OPTIONAL_FUNCTIONS),
                    help="comma-separated; the simulated cell is cell:peg, cell:hex-nut, cell:l-bracket; hartmann6edge and "
                         "styblinski4edge (optima on a bound, slope 0 and not) are two more (none in the default)")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--table", action="store_true", help="only print the tables of stored results")
    ap.add_argument("--results", default=os.path.join(OUT, "results.jsonl"), help="the JSON-lines store")
    ap.add_argument("--paired-against", help="print each method against this one, paired by seed")
    ap.add_argument("--paired-stat", choices=["median", "mean"], default="median",
                    help="with --paired-against: the median or the mean log2 ratio per cell (mean: with seed counts)")
    ap.add_argument("--engram-exe", help="a prebuilt ask_tell binary (default: build target/release/...)")
    ap.add_argument("--trace", action="store_true",
                    help="new runs' rows carry every observed point's true regret and coordinates on a bound")
    ap.add_argument("--bounds", action="store_true",
                    help="with --table: the traced runs' points and recommendations on the box's bounds")
    args = ap.parse_args()
    if args.trace:
        os.environ["PEERS_TRACE"] = "1"  # read by the workers
    methods = args.methods.split(",")
    noises = [float(v) for v in args.noise.split(",")]
    os.makedirs(OUT, exist_ok=True)
    results = args.results
    if args.engram_exe:
        os.environ["ENGRAM_ASK_TELL"] = os.path.abspath(args.engram_exe)
    opener = gzip.open if results.endswith(".gz") else open
    rows = [json.loads(l) for l in opener(results, "rt")] if os.path.exists(results) else []
    failed = [r for r in rows if r.get("regret") is None]
    if failed:
        print(f"{len(failed)} failed runs left out of the tables, e.g. {failed[0]}", file=sys.stderr)
    rows = [r for r in rows if r.get("regret") is not None]
    if results.endswith(".gz") and not args.table:
        sys.exit("a .gz store is read-only: use --table, or decompress it to add runs")
    if args.table and args.paired_against and os.path.realpath(sys.prefix) != os.path.realpath(VENV):
        # The paired table's Wilcoxon test is scipy's: run it from the bench venv.
        python = ensure_venv()
        os.execv(python, [python, *sys.argv])
    if not args.table:
        if any(m.startswith("engram") for m in methods) and not args.engram_exe:
            subprocess.run(["cargo", "build", "-q", "--release", "-p", "engram-bo", "--example", "ask_tell"],
                           cwd=ROOT, check=True)
        if any(f.startswith("cell:") for f in args.functions.split(",")):
            subprocess.run(["cargo", "build", "-q", "--release", "--bin", "engram"], cwd=ROOT, check=True)
        python = ensure_venv()
        if "hebo" in methods:
            ensure_venv(VENV_HEBO, PINS_HEBO)
        if os.path.realpath(sys.prefix) != os.path.realpath(VENV):
            os.execv(python, [python, *sys.argv])
        done = {(r["function"], r["noise"], r["method"], r["seed"]) for r in rows}
        jobs = []  # seed-major, so that an interrupted benchmark has balanced cells
        for seed in range(args.seeds):
            for noise in noises:
                for name in args.functions.split(","):
                    for m in methods:
                        job = (name, 0.0 if FUNCTIONS[name][4] else noise, m, seed)
                        if m.endswith("+counts") and not FUNCTIONS[name][4]:
                            continue  # counts exist only for success rates
                        if job not in done and job not in jobs:
                            jobs.append(job)
        print(f"{len(jobs)} runs to do", file=sys.stderr)
        with ProcessPoolExecutor(args.jobs) as pool, open(results, "a") as out:
            for i, row in enumerate(pool.map(one, jobs)):
                out.write(json.dumps(row) + "\n")
                out.flush()
                rows.append(row)
                what = (f"regret {row['regret']:.4g}, {row['wall']:.1f} s" if row["regret"] is not None
                        else f"failed: {row.get('error')}")
                print(f"[{i + 1}/{len(jobs)}] {row['function']} {row['noise']} {row['method']} {row['seed']}: {what}",
                      file=sys.stderr)
    for noise in noises:
        if args.bounds:
            print(bounds_table(rows, noise, methods, args.functions.split(",")))
        elif args.paired_against:
            print(paired_table(rows, noise, args.paired_against, methods, args.functions.split(","),
                               args.paired_stat))
        else:
            print(table(rows, noise, methods, args.functions.split(",")))
        print()


if __name__ == "__main__":
    main()
