"""MeTTA experiments of issue 11 as job lists: ``.venv/bin/python bench/perf/metta_sweeps.py SWEEP [-j N]``.

Sweeps (each job is one ``metta_experiment.py`` process, one object; rows appended to
``--out``, default ``/tmp/metta-sweeps/SWEEP.jsonl``; jobs whose tag is already there are skipped,
so an interrupted sweep resumes):

- ``table1``: the paper's Table 1 analogue. ``gt-perturbed`` init (hull1v mesh, GT viewpoint plus a
  perturbation of d degrees on elevation *and* azimuth, d in -15, -10, -5, 5, 10, 15), with and
  without self-calibration (``camera.lr_deg = 0`` and ``camera.pre_lr_deg = 0``), plus the unperturbed run of each.
- ``init``: initialisation ablation (the paper's Fig. 4 and Fig. 6): ellipsoid, hull1v and the learned
  base model (``occnet-procedural-ours``), each with and without the radius pre-optimisation
  (``camera.pre_iters = 0``). (gt-perturbed at d = 0 is hull1v's mesh at the GT camera, which is what
  hull1v already starts from, so it is the ``table1`` reference run.)
- ``iters``: error against run time: 50, 100, 200, 400, 1000 iterations at tet grids 24 and 32.
- ``calib-lr``: does self-calibration recover the perturbation with a larger camera step? chair_00,
  d = -10, 10, ``camera.lr_deg`` 0.3 and 1.0 (the preset's 0.1 is in ``table1``).
- ``calib``: issue 28's Table 1 analogue on 6 objects that are not bodies of revolution (a body of
  revolution cannot show an azimuth error), 3 synthetic and 3 shared GSO ones, d in -15, -10, 10, 15 and
  the d = 0 reference, with the stage-1 angle calibration (``camera.pre_lr_deg = 0.5``) ("new") and the
  radius only (``camera.pre_lr_deg = 0``, "old"; d = -15 and +10 first, so a cut-short sweep still has both signs
  and sizes). Since session 16 "new" is the CPU preset's own setting for estimated viewpoints (``pre_angles``).
(The out-of-distribution repair on the GSO objects runs through the harness: ``bench/configs/metta_gso.toml``.)

Every job fixes the iteration count and switches the time budget off (``optim.time_budget_s = 0``)
so the result does not depend on how loaded the machine is; wall time is recorded per row.
``summarise SWEEP`` prints the Markdown tables written to ``bench/perf/results/metta_sweeps.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from _common import REPO, RESULTS, SHARED_DATA

EXPERIMENT = Path(__file__).with_name("metta_experiment.py")
VARIANT = "metta-views-degraded"
T1_ITEMS = [("synthetic", "chair_00"), ("gso", "My_First_Rolling_Lion")]
INIT_ITEMS = [("synthetic", "chair_00"), ("gso", "Cole_Hardware_Mug_Classic_Blue")]
ITER_ITEM = ("synthetic", "table_00")
PERTURBATIONS = (-15, -10, -5, 5, 10, 15)
CALIB_ITEMS = [("synthetic", "chair_00"), ("synthetic", "table_01"), ("synthetic", "toy_vehicle_00"),
               ("gso", "My_First_Rolling_Lion"), ("gso", "Air_Hogs_Wind_Flyers_Set_Airplane_Red"),
               ("gso", "Weisshai_Great_White_Shark")]
CALIB_NEW = ("camera.pre_lr_deg=0.5",)  # the CPU preset's own since session 16 (gt-perturbed is an estimated viewpoint)
CALIB_OLD = ("camera.pre_lr_deg=0.0",)  # stage 1 learns the radius only (the preset before session 16)
NO_BUDGET = ["--set", "optim.time_budget_s=0"]


def _job(tag, dataset, item, variant=VARIANT, init="hull1v", sets=(), init_opts=(), iterations=None, export=True):
    argv = ["--tag", tag, "--dataset", dataset, "--item", item, "--variant", variant, "--init", init, *NO_BUDGET]
    if not export:
        argv += ["--no-export"]
    if dataset == "gso":
        argv += ["--root", str(SHARED_DATA / "gso")]
    for s in sets:
        argv += ["--set", s]
    for s in init_opts:
        argv += ["--init-opt", s]
    if iterations:
        argv += ["--iterations", str(iterations)]
    return tag, argv


def jobs(sweep: str) -> list[tuple[str, list[str]]]:
    out = []
    if sweep == "table1":
        for ds, item in T1_ITEMS:
            out.append(_job(f"{item}|d=0|calib", ds, item, init="gt-perturbed"))
            for d in PERTURBATIONS:
                opts = (f"d_elev={d}", f"d_azim={d}")
                out.append(_job(f"{item}|d={d}|calib", ds, item, init="gt-perturbed", init_opts=opts))
                out.append(_job(f"{item}|d={d}|nocalib", ds, item, init="gt-perturbed", init_opts=opts,
                                sets=("camera.lr_deg=0.0", "camera.pre_lr_deg=0.0")))
    elif sweep == "calib":
        order = [("new", -15), ("new", 10), ("new", 0), ("old", 0), ("old", -15), ("old", 10),
                 ("new", -10), ("new", 15), ("old", -10), ("old", 15)]
        for which, d in order:
            for ds, item in CALIB_ITEMS:
                opts = (f"d_elev={d}", f"d_azim={d}")
                out.append(_job(f"{item}|d={d}|{which}", ds, item, init="gt-perturbed", init_opts=opts,
                                sets=CALIB_NEW if which == "new" else CALIB_OLD, export=False))
    elif sweep == "calib-lr":
        for d in (-10, 10):
            for lr in (0.3, 1.0):
                opts = (f"d_elev={d}", f"d_azim={d}")
                out.append(_job(f"chair_00|d={d}|lr={lr}", "synthetic", "chair_00", init="gt-perturbed",
                                init_opts=opts, sets=(f"camera.lr_deg={lr}",)))
    elif sweep == "init":
        for ds, item in INIT_ITEMS:
            for init in ("ellipsoid", "hull1v", "occnet-procedural-ours"):
                for pre in (True, False):
                    sets = () if pre else ("camera.pre_iters=0",)
                    out.append(_job(f"{item}|{init}|{'pre' if pre else 'nopre'}", ds, item, init=init, sets=sets))
    elif sweep == "iters":
        ds, item = ITER_ITEM
        for res in (24, 32):
            for n in (50, 100, 200, 400, 1000):
                out.append(_job(f"{item}|grid={res}|iters={n}", ds, item, sets=(f"grid.resolution={res}",),
                                iterations=n))
    else:
        raise SystemExit(f"unknown sweep {sweep!r}: table1, calib, calib-lr, init, iters")
    return out


def _done(path: Path) -> set[str]:
    if not path.exists():
        return set()
    return {json.loads(line)["tag"] for line in path.read_text().splitlines() if line.strip()}


def run(sweep: str, out: Path, parallel: int, threads: int) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    todo = [(t, a) for t, a in jobs(sweep) if t not in _done(out)]
    print(f"{sweep}: {len(todo)} jobs to run -> {out}", flush=True)
    env = dict(os.environ, OMP_NUM_THREADS=str(threads))

    def one(job):
        tag, argv = job
        cmd = [sys.executable, str(EXPERIMENT), *argv, "--threads", str(threads), "--out", str(out),
               "--work", str(out.parent / f"work-{out.stem}")]
        p = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True)
        msg = "ok" if p.returncode == 0 else f"rc={p.returncode}: {p.stderr.strip().splitlines()[-1:]}"
        print(f"  {tag}: {msg}", flush=True)

    with ThreadPoolExecutor(parallel) as ex:
        list(ex.map(one, todo))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep", help="table1 | calib | calib-lr | init | iters | summarise")
    ap.add_argument("what", nargs="?", help="for summarise: the sweep")
    ap.add_argument("-j", "--parallel", type=int, default=1)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    if a.sweep == "summarise":
        from metta_sweeps_summary import summarise  # noqa: PLC0415 (a sibling script)

        sweep = a.what or "table1"
        print(summarise(sweep, a.out or Path(f"/tmp/metta-sweeps/{sweep}.jsonl")))
        return 0
    run(a.sweep, a.out or Path(f"/tmp/metta-sweeps/{a.sweep}.jsonl"), a.parallel, a.threads)
    return 0


if __name__ == "__main__":
    sys.exit(main())
