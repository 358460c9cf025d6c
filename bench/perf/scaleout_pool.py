"""``make bench`` cold with the worker pool against the fresh-process executor, side by side.

    python bench/perf/scaleout_pool.py [--config bench/configs/default.toml] [--executors pool,process] [--nice 10]

Starts one cold ``svrbench run CONFIG --executor E --out WORK/out_E`` per executor at the same time, each
with a fresh ``SVRBENCH_CACHE`` (so the synthetic set is generated too), so both see the same machine load;
samples the record counts every ``--poll`` seconds; reports each wall time, the records each had made when
the first finished (the throughput ratio while both ran, the fair figure on a loaded machine) and whether
the records are identical (record.json minus timings). Writes ``bench/perf/results/scaleout_pool.md``.
Run it from a checkout that nothing edits meanwhile (workers import modules lazily).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import REPO, publish  # noqa: E402


def comparable(out: Path) -> dict:
    res = {}
    for p in (out / "records").rglob("record.json"):
        r = json.loads(p.read_text())
        r.pop("timings", None)
        r["trace"] = [{k: v for k, v in s.items() if k != "elapsed_s"} for s in r.get("trace") or []]
        res[str(p.relative_to(out))] = json.dumps(r, sort_keys=True)
    return res


def count(out: Path) -> int:
    return sum(1 for _ in (out / "records").rglob("record.json")) if (out / "records").is_dir() else 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(REPO / "bench" / "configs" / "default.toml"))
    ap.add_argument("--executors", default="pool,process")
    ap.add_argument("--nice", type=int, default=10)
    ap.add_argument("--poll", type=float, default=10.0)
    ap.add_argument("--work", help="folder for the runs and caches (default: a temporary one, kept)")
    a = ap.parse_args(argv)
    work = Path(a.work or tempfile.mkdtemp(prefix="svrbench-pool-"))
    names = a.executors.split(",")
    procs, t0, ends, samples = {}, time.time(), {}, []
    for e in names:
        env = {**os.environ, "SVRBENCH_CACHE": str(work / f"cache_{e}")}
        log = open(work / f"{e}.log", "wb")
        procs[e] = subprocess.Popen(["nice", "-n", str(a.nice), sys.executable, "-m", "svrbench.bench", "run",
                                     a.config, "--out", str(work / f"out_{e}"), "--executor", e, "--quiet"],
                                    stdout=log, stderr=subprocess.STDOUT, env=env)
    while len(ends) < len(procs):
        time.sleep(a.poll)
        now = time.time() - t0
        samples.append((now, {e: count(work / f"out_{e}") for e in names}, os.getloadavg()[0]))
        for e, p in procs.items():
            if e not in ends and p.poll() is not None:
                ends[e] = (now, p.returncode)
    first = min(ends, key=lambda e: ends[e][0])
    at_first = next(s for s in samples if s[0] >= ends[first][0])[1]
    recs = {e: comparable(work / f"out_{e}") for e in names}
    ref = recs[names[0]]
    lines = [f"# make bench cold, executors side by side: {', '.join(names)}", "",
             f"Command: `python bench/perf/scaleout_pool.py --config {a.config} --executors {a.executors} --nice {a.nice}`",
             f"Machine: {os.cpu_count()} CPUs; load average (1 min) during the runs {min(s[2] for s in samples):.1f}"
             f"-{max(s[2] for s in samples):.1f}; {time.strftime('%Y-%m-%d %H:%M')}", "",
             f"| executor | wall s (rc) | records when {first} finished | records identical to {names[0]} |",
             "|---|---|---|---|"]
    for e in names:
        same = sum(1 for k, v in recs[e].items() if ref.get(k) == v)
        lines.append(f"| {e} | {ends[e][0]:.0f} ({ends[e][1]}) | {at_first[e]} | {same} of {len(recs[e])} |")
    lines.append("")
    for e in names:
        if e != first and at_first[e]:
            lines.append(f"- throughput while both ran: {first} {at_first[first] / at_first[e]:.2f}x {e}; "
                         f"wall {ends[e][0] / ends[first][0]:.2f}x ({e} ran alone for its last "
                         f"{ends[e][0] - ends[first][0]:.0f} s)")
    publish("scaleout_pool.md", lines)
    return 0 if all(len(r) == len(ref) and r == ref for r in recs.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
