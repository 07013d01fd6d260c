"""The continuous refinement's answers under other machines' BLAS kernels, beside this machine's.

OpenBLAS picks its kernels by CPU (``OPENBLAS_CORETYPE`` overrides the choice), and SLSQP's path
follows their rounding, so a change to ``twomass.design.exact`` can give another answer on
another machine while every test here passes. This runs 16 refinements (Table I robust to k at
1 ms and its eight neighbours, theta_f 0.9/1/1.1 rad x Umax 3.6/3.8/4.0 mN·m; Table I nominal;
the two plants of ``bench_plants.py``, nominal and robust, at a fifth of their hardware period;
the user plant robust at 10 ms; Table I robust at the paper's 5 ms) once per kernel, each in a
child process with one BLAS thread, and prints per case:

* tf* under each kernel and their spread (max - min) / min: the baseline is this machine's own
  kernels (``native``), in the same run;
* SLSQP iterations under each kernel (every solve of the refinement, restarts included);
* for ``native``: the LP design's time, the refinement's, and their ratio (issue 25's target for
  Table I robust: at most 2);
* whether each answer is certified.

Run: ``python benchmarks/bench_kernels.py [--kernels native,Haswell,Sandybridge,Nehalem]``
(about 20 s).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

from twomass.core import threads


def cases() -> list[tuple]:
    """``(name, plant, theta_f rad, umax N·m, robust, T s)`` of the 16 refinements; the plants and
    their hardware periods are ``bench_plants.PLANTS``."""
    from bench_plants import PLANTS

    t1, _, _, t1_T = PLANTS["Table I"]
    out = [
        (f"Table I robust {th:g} rad {um * 1e3:.1f} mN·m", t1, th, um, ("k",), 1e-3)
        for th in (0.9, 1.0, 1.1)
        for um in (3.6e-3, 3.8e-3, 4.0e-3)
    ]
    out.append(("Table I nominal", t1, 1.0, 3.8e-3, (), 1e-3))
    for name, short in (("user plant (issue 22)", "user"), ("stiff and light", "stiff")):
        plant, theta, umax, T = PLANTS[name]
        out += [
            (f"{short} {kind} {T / 5 * 1e3:g} ms", plant, theta, umax, robust, T / 5)
            for kind, robust in (("nominal", ()), ("robust", ("k",)))
        ]
        if short == "user":  # the case that ran 29 minutes at its hardware period
            out.append((f"user robust {T * 1e3:g} ms", plant, theta, umax, ("k",), T))
    out.append((f"Table I robust {t1_T * 1e3:g} ms", t1, 1.0, 3.8e-3, ("k",), t1_T))
    return out


def child() -> None:
    """Refine every case in this process, one JSON line each."""
    from twomass import DesignProblem, min_time
    from twomass.design.exact import refine

    for name, plant, theta, umax, robust, T in cases():
        t0 = time.perf_counter()
        design = min_time(DesignProblem(plant, theta_f=theta, umax=umax, robust=robust), T=T)
        t1 = time.perf_counter()
        iterations = []
        e = refine(design, progress=lambda *a, its=iterations: its.append(1))
        t2 = time.perf_counter()
        row = {"case": name, "tf": e.tf, "certified": e.certified, "iterations": len(iterations)}
        print(json.dumps({**row, "design_s": t1 - t0, "refine_s": t2 - t1}), flush=True)


def run_kernel(kernel: str) -> dict:
    """The 16 refinements in a child process under ``kernel`` (``native``: this machine's)."""
    env = threads.child_env(threads=1)
    env.pop("OPENBLAS_CORETYPE", None)
    if kernel != "native":
        env["OPENBLAS_CORETYPE"] = kernel
    cmd = [sys.executable, __file__, "--child"]
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    if r.returncode != 0:
        raise SystemExit(f"kernel {kernel}: the child failed\n{r.stderr[-2000:]}")
    return {row["case"]: row for row in map(json.loads, r.stdout.splitlines())}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kernels", default="native,Haswell,Sandybridge,Nehalem")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        return child()
    kernels = args.kernels.split(",")
    if kernels[0] != "native":
        kernels.insert(0, "native")
    print(
        f"python {sys.version.split()[0]}; OPENBLAS_CORETYPE of this shell: {os.environ.get('OPENBLAS_CORETYPE', '-')}"
    )
    runs = {k: run_kernel(k) for k in kernels}
    base = runs["native"]
    print(
        f"{'case':<32}{'tf* (native)':>14}{'spread':>9}  {'iterations ' + '/'.join(kernels):<40}"
        f"{'design s':>9}{'refine s':>9}{'ratio':>7}  certified"
    )
    worst, total = 0.0, dict.fromkeys(kernels, 0)
    for name, row in base.items():
        tfs = [runs[k][name]["tf"] for k in kernels]
        spread = (max(tfs) - min(tfs)) / min(tfs)
        worst = max(worst, spread)
        its = [runs[k][name]["iterations"] for k in kernels]
        for k, n in zip(kernels, its, strict=True):
            total[k] += n
        cert = all(runs[k][name]["certified"] for k in kernels)
        ratio = row["refine_s"] / row["design_s"]
        print(
            f"{name:<32}{row['tf']:>14.10f}{spread:>9.1e}  {'/'.join(map(str, its)):<40}"
            f"{row['design_s']:>9.3f}{row['refine_s']:>9.3f}{ratio:>6.1f}x  {'all' if cert else 'NOT ALL'}"
        )
    print(f"iterations in all: {', '.join(f'{k} {n}' for k, n in total.items())}; worst spread {worst:.1e}")
    print(
        "targets: every answer certified under every kernel; Table I robust (1 rad, 3.8 mN·m) ratio at most 2"
    )


if __name__ == "__main__":
    main()
