"""`mavid bench table2`: the paper's Table 2 experiment, paper vs default vs output-error fit."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rich.table import Table

from mavid.cli_checks import seed
from mavid.console import console as make_console
from mavid.errors import MavidError
from mavid.identify import identify, kernel
from mavid.trials import write_trial
from sitl.experiment import ATTEMPTS, OPERATORS, SUBSTEPS, T_TRUE, ZETAS, paper_trials

HELP = "reproduce the paper's Table 2 (500 operator trials) for paper/default/oe methods"
METHODS = ("paper", "default", "oe")
# default-numpy: the default method on its numpy/scipy reference path (no C kernel)
BENCH_METHODS = METHODS + ("default-numpy",)
PAPER_TABLE2 = {0.25: (0.5006, 0.249), 0.5: (0.5038, 0.511), 0.75: (0.5019, 0.7495),
                1.0: (0.5025, 0.9955), 1.25: (0.5031, 1.2424)}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--trials", type=int, default=OPERATORS * len(ZETAS) * ATTEMPTS,
                   help="number of trials (default 500 = 20 operators x 5 zeta x 5 attempts)")
    p.add_argument("--noise", type=float, default=0.0,
                   help="output noise sigma as a fraction of the step amplitude (e.g. 0.01)")
    p.add_argument("--seed", type=int, default=0, help="random seed of operators and trials")
    p.add_argument("--methods", default=",".join(BENCH_METHODS),
                   help="comma-separated methods to run (default paper,default,oe,default-numpy;"
                        " default-numpy is the default method without its C kernel)")
    p.add_argument("--substeps", type=int, default=SUBSTEPS,
                   help="operator/plant steps per recorded sample (default %(default)s: the "
                        "stick held over each sample; 5: sampled from a 1 kHz stick, which the "
                        "default and oe methods are then told: input_hold='foh')")
    p.add_argument("--save", metavar="DIR", help="also write the trials as text files")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")


@dataclass
class MethodStats:
    T: dict[float, list[float]] = field(default_factory=lambda: {z: [] for z in ZETAS})
    zeta: dict[float, list[float]] = field(default_factory=lambda: {z: [] for z in ZETAS})
    seconds: list[float] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)

    def rel_errors(self) -> tuple[np.ndarray, np.ndarray]:
        eT = [abs(v - T_TRUE) / T_TRUE for z in ZETAS for v in self.T[z]]
        ez = [abs(v - z) / z for z in ZETAS for v in self.zeta[z]]
        return np.asarray(eT) * 100, np.asarray(ez) * 100


def run_bench(trials: int, noise: float, seed: int, methods: list[str],
              save: str | None = None, progress: bool = True,
              substeps: int = SUBSTEPS) -> dict[str, MethodStats]:
    stats = {m: MethodStats() for m in methods}
    # What the recording is: the stick held at the log rate, or sampled from a faster one.
    hold = "zoh" if substeps == 1 else "foh"
    if save:
        Path(save).mkdir(parents=True, exist_ok=True)
    console = make_console(stderr=True)
    with console.status("") as status:
        for i, tr in enumerate(paper_trials(trials, noise, seed, substeps)):
            if progress:
                status.update(f"table2: trial {i + 1}/{trials}")
            if save:
                write_trial(Path(save) / f"{tr.name}.txt", tr.t, tr.y, tr.u)
            z = tr.truth.zeta
            for m in methods:
                t0 = time.perf_counter()
                try:
                    if m == "default-numpy":
                        with kernel.disabled():
                            r = identify(tr.t, tr.u, tr.y, name=tr.name, input_hold=hold)
                    else:
                        r = identify(tr.t, tr.u, tr.y, method=m, name=tr.name,
                                     input_hold=hold)
                except MavidError as exc:
                    stats[m].failures.append(f"{tr.name}: {exc}")
                    continue
                stats[m].seconds.append(time.perf_counter() - t0)
                stats[m].T[z].append(r.T)
                stats[m].zeta[z].append(r.zeta)
    return stats


def summary(stats: dict[str, MethodStats]) -> dict:
    out = {}
    for m, s in stats.items():
        eT, ez = s.rel_errors()
        out[m] = {
            "per_zeta": {str(z): {"T_mean": _mean(s.T[z]), "zeta_mean": _mean(s.zeta[z]),
                                  "n": len(s.T[z])} for z in ZETAS},
            "T_err_mean_pct": _stat(np.mean, eT), "T_err_median_pct": _stat(np.median, eT),
            "T_err_max_pct": _stat(np.max, eT),
            "zeta_err_mean_pct": _stat(np.mean, ez), "zeta_err_median_pct": _stat(np.median, ez),
            "zeta_err_max_pct": _stat(np.max, ez),
            "ms_per_trial": _stat(np.mean, np.asarray(s.seconds) * 1000),
            "failures": len(s.failures),
        }
    return out


def _mean(v: list[float]) -> float:
    return float(np.mean(v)) if v else math.nan


def _stat(f, a: np.ndarray) -> float:
    return float(f(a)) if a.size else math.nan


def print_tables(summ: dict, noise: float, trials: int) -> None:
    console = make_console()
    methods = list(summ)
    t = Table(title=f"Table 2 - given vs identified (mean over trials), {trials} trials, "
                    f"noise {noise:g} x step amplitude")
    t.add_column("T given")
    t.add_column("zeta given")
    t.add_column("paper's Table 2\nT / zeta", justify="right")
    for m in methods:
        t.add_column(f"{m}\nT", justify="right")
        t.add_column(f"{m}\nzeta", justify="right")
    for z in ZETAS:
        row = [f"{T_TRUE:g}", f"{z:g}", "{:.4f} / {:.4f}".format(*PAPER_TABLE2[z])]
        for m in methods:
            pz = summ[m]["per_zeta"][str(z)]
            row += [f"{pz['T_mean']:.4f}", f"{pz['zeta_mean']:.4f}"]
        t.add_row(*row)
    console.print(t)
    e = Table(title="Relative error over all trials (%) and cost")
    e.add_column("method")
    for c in ("T mean", "T median", "T max", "zeta mean", "zeta median", "zeta max",
              "ms/trial", "failed"):
        e.add_column(c, justify="right")
    for m in methods:
        s = summ[m]
        e.add_row(m, *(f"{s[k]:.3f}" for k in ("T_err_mean_pct", "T_err_median_pct",
                                               "T_err_max_pct", "zeta_err_mean_pct",
                                               "zeta_err_median_pct", "zeta_err_max_pct")),
                  f"{s['ms_per_trial']:.2f}", str(s["failures"]))
    e.add_row("paper (reported)", "", "", "0.8", "", "", "1.2", "", "")
    console.print(e)
    if "default" in summ and "oe" in summ:
        d, o = summ["default"]["ms_per_trial"], summ["oe"]["ms_per_trial"]
        how = "with its C kernel" if kernel.available() else "numpy path: kernel not built"
        console.print(f"default ({how}) is {o / d:.1f}x faster per trial than the "
                      "output-error fit")
    if "default-numpy" in summ and "oe" in summ:
        d, o = summ["default-numpy"]["ms_per_trial"], summ["oe"]["ms_per_trial"]
        console.print(f"default on its numpy reference path is {o / d:.1f}x faster")


def run(args: argparse.Namespace) -> int:
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    bad = [m for m in methods if m not in BENCH_METHODS]
    if bad:
        raise MavidError(f"unknown method(s) {', '.join(bad)}; choose from "
                         f"{', '.join(BENCH_METHODS)}")
    seed(args.seed)
    if args.substeps < 1:
        raise MavidError("--substeps must be >= 1")
    if args.trials < 1:
        raise MavidError("--trials must be >= 1")
    if not (0 <= args.noise < 1):
        raise MavidError("--noise is a fraction of the step amplitude, 0 <= noise < 1")
    stats = run_bench(args.trials, args.noise, args.seed, methods, args.save,
                      substeps=args.substeps)
    summ = summary(stats)
    if args.json:
        json.dump({"trials": args.trials, "noise": args.noise, "seed": args.seed,
                   "substeps": args.substeps, "kernel": kernel.available(),
                   "methods": summ}, sys.stdout, indent=1)
        print()
    else:
        print_tables(summ, args.noise, args.trials)
        for m, s in stats.items():
            for f in s.failures[:5]:
                print(f"  {m} failed: {f}", file=sys.stderr)
    return 0
