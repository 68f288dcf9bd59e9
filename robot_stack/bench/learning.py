"""`robot-stack bench learning`: the paper's regression problems, every method, one core.

Problem 1 (sinusoids): train on Task 1 (e = -1.6), Task 2 (3 sin(2 pi 2 z)),
Task 3 (3 sin(2 pi 6 z)); held-out Task 4 (3 sin(2 pi 4 z)); on the heights a
load-carrying closed loop visits (0.3 m) and on [0, 1] (where Task 4 is
orthogonal to every training frequency: nothing can learn it).
Problem 2 (sin + exp): e = a sin(-2 pi w_bar z0) + b exp([z0, z0_dot] . k),
w_bar = -3, k = [1, 1]; 15 training tasks (a, b) in [-6, 6] x [-8, 8],
held-out (6, -8); multi-task trained on 5 tasks and the network on 10 (paper
Table III); single-task on the first 3 training tasks.
For each method: K adapted by the Kalman filter on a stream of held-out
samples (very low process noise, measurement noise at its true value, as in
the paper), then RMSE against the noiseless error and mean NLL on a separate
held-out test run, and the training time. Also timed: multi-task training on
3 tasks x 500 samples, and one KalmanAdapter.update for 6 features.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print the records as a JSON list")
    parser.add_argument("--quick", action="store_true", help="small data and few methods (smoke test)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--cpu", type=int, default=0, help="pin to this CPU (one core); -1 to not pin")
    parser.add_argument("--problem", choices=["sinusoid", "sin_exp", "all"], default="all")


def _one_core(cpu: int) -> None:
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    if cpu >= 0 and hasattr(os, "sched_setaffinity"):
        try:
            os.sched_setaffinity(0, {cpu})
        except OSError:
            pass


def _methods(problem: str, train, quick: bool, seed: int):
    """(label, n_training_tasks, n_features, fit) for each method of a problem."""
    from robot_stack.learning import fit_multitask, fit_nn, fit_offset, fit_singletask

    nn_iter = 300 if quick else 2000
    if problem == "sinusoid":
        mt_tasks, nn_tasks, st_tasks = train, train, train
    else:
        mt_tasks, nn_tasks, st_tasks = train[:5], train[:10], train[:3]
    out = [("offset", len(train), 1, lambda: fit_offset(train, seed=seed))]
    for i, t in enumerate(st_tasks):
        out.append((f"single-task ({t.name.split('(')[0]})", 1, 6, lambda t=t: fit_singletask(t, 3, seed=seed)))
    out.append(("multi-task (6)", len(mt_tasks), 6, lambda: fit_multitask(mt_tasks, 3, seed=seed)))
    out.append(("multi-task (9)", len(mt_tasks), 9, lambda: fit_multitask(mt_tasks, 4, seed=seed, bias=True)))
    for L in ((9,) if quick else (9, 20)):
        out.append((f"neural network (L={L})", len(nn_tasks), L,
                    lambda L=L: fit_nn(nn_tasks, hidden=(50, 50), n_features=L, seed=seed, n_iter=nn_iter)))
    return out


def _cases(args, opts):
    from robot_stack.learning import paper_problems as pp

    closed_loop = (0.35, 0.65)
    cases = []
    if args.problem in ("sinusoid", "all"):
        uniform = dataclasses.replace(opts, uniform=True)
        for label, domain, o in (("closed-loop 0.3 m", closed_loop, opts), ("uniform [0, 1]", (0.0, 1.0), uniform)):
            train, _ = pp.sinusoid_tasks(domain, args.seed, o)
            stream, truth = pp.sinusoid_tasks(domain, args.seed + 101, o, names=("task4",))
            test, _ = pp.sinusoid_tasks(domain, args.seed + 202, o, names=("task4",))
            cases.append(("sinusoid", label, train, stream[0], test[0], truth["task4"]))
    if args.problem in ("sin_exp", "all"):
        params = pp.sin_exp_parameters(15, args.seed)
        train, _ = pp.sin_exp_tasks(params, closed_loop, args.seed, opts)
        stream, truth = pp.sin_exp_tasks([(6.0, -8.0)], closed_loop, args.seed + 101, opts, prefix="held")
        test, _ = pp.sin_exp_tasks([(6.0, -8.0)], closed_loop, args.seed + 202, opts, prefix="held")
        cases.append(("sin_exp", "closed-loop 0.3 m", train, stream[0], test[0], list(truth.values())[0]))
    return cases


def kalman_update_timing(n: int = 3000) -> dict:
    """Median and p99 [us] of one KalmanAdapter.update(z, y) with 6 trigonometric features."""
    import numpy as np

    from robot_stack.learning import ComponentModel, ErrorModel, KalmanAdapter, TrigFeatures

    model = ErrorModel([ComponentModel(TrigFeatures(np.array([[0.1], [2.0], [6.0]])), np.ones(6), [0.01])],
                       input_names=["load_z"], output_names=["load_acc_z"])
    ad = KalmanAdapter(model, sigma_q=1e-6, sigma_r=0.01)
    rng = np.random.default_rng(0)
    zs = rng.uniform(0.35, 0.65, size=(n, 1))
    ys = rng.normal(size=n)
    times = np.empty(n)
    clock = time.perf_counter_ns
    for i in range(n):
        z, y = zs[i], ys[i]
        t0 = clock()
        ad.update(z, y)
        times[i] = clock() - t0
    from robot_stack.bench.timing_stats import duration_stats

    return {**duration_stats(times[n // 10:]), "samples": n}


def run(args: argparse.Namespace) -> int:
    _one_core(args.cpu)
    from robot_stack.machine import machine_line
    from robot_stack.learning import paper_problems as pp
    from robot_stack.learning.evaluation import adapted_scores

    opts = pp.TrajectoryOptions(n_samples=150 if args.quick else 500)
    sigma_q, sigma_r = 1e-6, opts.noise_std**2
    records = []
    header = (f"{'problem':<10}{'domain':<19}{'method':<28}{'tasks':>6}{'feat':>5}"
              f"{'RMSE':>9}{'NLL':>9}{'train s':>9}")
    if not args.json:
        print(machine_line())
        print(f"config: {opts.n_samples} samples/task, noise std {opts.noise_std}, Kalman sigma_q {sigma_q}, "
              f"sigma_r {sigma_r} (true), seed {args.seed}, one core (cpu {args.cpu})")
        print(header)
    for problem, domain, train, stream, test, truth in _cases(args, opts):
        for label, n_tasks, n_feat, fit in _methods(problem, train, args.quick, args.seed):
            t0 = time.process_time()
            model = fit()
            train_s = time.process_time() - t0
            s = adapted_scores(model, stream, test, truth, sigma_q, sigma_r)
            rec = {"problem": problem, "domain": domain, "method": label, "train_tasks": n_tasks,
                   "n_features": n_feat, "samples_per_task": opts.n_samples, "rmse": s["rmse"],
                   "nll": s["nll"], "train_time_s": train_s}
            records.append(rec)
            if not args.json:
                print(f"{problem:<10}{domain:<19}{label:<28}{n_tasks:>6}{n_feat:>5}"
                      f"{s['rmse']:>9.3f}{s['nll']:>9.3f}{train_s:>9.2f}", flush=True)
    timing = kalman_update_timing()
    records.append({"problem": "timing", "method": "KalmanAdapter.update (6 features)", **timing})
    mt = [r for r in records if r.get("problem") == "sinusoid" and r.get("method") == "multi-task (6)"]
    if args.json:
        print(json.dumps(records, indent=1))
    else:
        print(f"KalmanAdapter.update, 6 features: median {timing['median_us']:.1f} us, "
              f"p99 {timing['p99_us']:.1f} us (target: median < 20 us)")
        for r in mt:
            print(f"multi-task training, 3 tasks x {r['samples_per_task']} samples ({r['domain']}): "
                  f"{r['train_time_s']:.2f} s CPU (target < 20 s)")
    return 0
