"""Markdown tables from the rows of ``metta_sweeps.py`` (``metta_sweeps.py summarise SWEEP``)."""

from __future__ import annotations

import json
import statistics
from pathlib import Path

from metta_experiment import _protocol, _scores


def _rows(path: Path) -> list[dict]:
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()]


def _wrap(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


def _angle_err(cam: dict, gt: dict) -> float:
    """Angular viewpoint error (degrees): elevation and azimuth differences, combined as a 2-norm."""
    return ((cam["elevation"] - gt["elevation"]) ** 2 + _wrap(cam["azimuth"] - gt["azimuth"]) ** 2) ** 0.5


def _view_err(r: dict) -> float:
    return _angle_err(r["camera"], r["gt_camera"])


def _init_view_err(r: dict) -> float:
    return _angle_err(r["init_camera"], r["gt_camera"])


def _mean(xs):
    xs = [x for x in xs if x is not None]
    return statistics.fmean(xs) if xs else float("nan")


def table1(rows: list[dict]) -> str:
    prot = _protocol()
    by = {r["tag"]: r for r in rows if r.get("status") == "ok"}
    items = sorted({t.split("|")[0] for t in by})
    lines = ["| item | self-calibration | n | Chamfer-L1 vs d=0 result | F@0.05 vs d=0 result | F@0.05 vs GT "
             "| view error init -> final (deg) |", "|---|---|---|---|---|---|---|"]
    overall = {"calib": [], "nocalib": []}
    for item in items:
        ref = by.get(f"{item}|d=0|calib")
        if ref is None:
            continue
        for mode in ("nocalib", "calib"):
            rs = [r for t, r in by.items() if t.startswith(item + "|") and t.endswith("|" + mode)
                  and "|d=0|" not in t]
            if not rs:
                continue
            vs_ref = [_scores(r["mesh"], ref["mesh"], "y-up", prot) for r in rs]
            row = (_mean([s["chamfer_l1"] for s in vs_ref]), _mean([s["f005"] for s in vs_ref]),
                   _mean([r["adapted_scores"]["f005"] for r in rs]), _mean([_init_view_err(r) for r in rs]),
                   _mean([_view_err(r) for r in rs]))
            overall[mode].append((len(rs), row))
            lines.append(f"| {item} | {'with' if mode == 'calib' else 'without'} | {len(rs)} | {row[0]:.4f} "
                         f"| {row[1]:.1f} | {row[2]:.1f} | {row[3]:.1f} -> {row[4]:.1f} |")
        lines.append(f"| {item} | reference (d = 0, with) | 1 | - | - | {ref['adapted_scores']['f005']:.1f} "
                     f"| {_init_view_err(ref):.1f} -> {_view_err(ref):.1f} |")
    return "\n".join(lines)


def calib_lr(rows: list[dict]) -> str:
    lines = ["| item | d (deg) | camera lr (deg/step) | view error init -> final (deg) | F@0.05 vs GT |", "|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: r["tag"]):
        if r.get("status") != "ok":
            lines.append(f"| {r['tag']} | | | failed: {r.get('reason', '')[:60]} | |")
            continue
        item, d, lr = r["tag"].split("|")
        lines.append(f"| {item} | {d[2:]} | {lr[3:]} | {_init_view_err(r):.1f} -> {_view_err(r):.1f} "
                     f"| {r['adapted_scores']['f005']:.1f} |")
    return "\n".join(lines)


def init(rows: list[dict]) -> str:
    lines = ["| item | init | radius pre-opt | F@0.05 init -> adapted | Chamfer-L1 init -> adapted | view error "
             "(deg) | s |", "|---|---|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: r["tag"]):
        if r.get("status") != "ok":
            lines.append(f"| {r['item']} | {r['init']} | | failed: {r.get('reason', '')[:60]} | | | |")
            continue
        item, init, pre = r["tag"].split("|")
        a, b = r["init_scores"], r["adapted_scores"]
        lines.append(f"| {item} | {init} | {'yes' if pre == 'pre' else 'no'} | {a['f005']:.1f} -> {b['f005']:.1f} "
                     f"| {a['chamfer_l1']:.4f} -> {b['chamfer_l1']:.4f} | {_view_err(r):.1f} | {r['total_s']:.0f} |")
    return "\n".join(lines)


def iters(rows: list[dict]) -> str:
    lines = ["| grid | iterations | F@0.05 | Chamfer-L1 | adapt s | total s | peak RSS MB |", "|---|---|---|---|---|---|---|"]
    ok = [r for r in rows if r.get("status") == "ok"]
    for r in sorted(ok, key=lambda r: (int(r["tag"].split("grid=")[1].split("|")[0]), r["iterations"])):
        grid = r["tag"].split("grid=")[1].split("|")[0]
        lines.append(f"| {grid} | {r['iterations']} | {r['adapted_scores']['f005']:.1f} "
                     f"| {r['adapted_scores']['chamfer_l1']:.4f} | {r['timings']['adapt_s']:.0f} | {r['total_s']:.0f} "
                     f"| {r['peak_rss_mb']:.0f} |")
    if ok:
        lines.append(f"| init ({ok[0]['init']}) | 0 | {ok[0]['init_scores']['f005']:.1f} "
                     f"| {ok[0]['init_scores']['chamfer_l1']:.4f} | | | |")
    return "\n".join(lines)


def calib(rows: list[dict]) -> str:
    """Issue 28's Table 1 analogue: per object and variant ("old": radius only in stage 1; "new": stage-1
    angles, the CPU preset's since session 16), over the perturbed runs: view error init -> final and the share recovered, consistency with the same
    variant's d = 0 result, F@0.05 against the GT; then the mean view error against iterations."""
    prot = _protocol()
    by = {r["tag"]: r for r in rows if r.get("status") == "ok"}
    items = list(dict.fromkeys(t.split("|")[0] for t in by))
    lines = ["| object | variant | n | view error init -> after stage 1 -> final (deg) | recovered | CD-L1 vs d=0 result "
             "| F@0.05 vs d=0 result | F@0.05 vs GT (d=0 run) |", "|---|---|---|---|---|---|---|---|"]
    allrec: dict = {"old": [], "new": []}
    curves: dict = {"old": {}, "new": {}}
    for item in items:
        for mode in ("old", "new"):
            ref = by.get(f"{item}|d=0|{mode}")
            rs = [r for t, r in by.items() if t.startswith(item + "|") and t.endswith("|" + mode) and "|d=0|" not in t]
            if not rs:
                continue
            # the perturbation (the record's init_camera is the camera after stage 1, which "new" moves)
            e0 = [2 ** 0.5 * abs(float(r["tag"].split("|d=")[1].split("|")[0])) for r in rs]
            e1 = [_view_err(r) for r in rs]
            e_pre = _mean([_init_view_err(r) for r in rs])
            rec = [1 - b / a for a, b in zip(e0, e1)]
            allrec[mode] += rec
            for r in rs:
                for it, el, az in r.get("trace_camera", []):
                    curves[mode].setdefault(it, []).append(_angle_err({"elevation": el, "azimuth": az}, r["gt_camera"]))
            cons = [_scores(r["mesh"], ref["mesh"], "y-up", prot) for r in rs] if ref else []
            c = (f"{_mean([x['chamfer_l1'] for x in cons]):.4f} | {_mean([x['f005'] for x in cons]):.1f}" if cons
                 else "- | -")
            gt = _mean([r["adapted_scores"]["f005"] for r in rs])
            gt0 = f" ({ref['adapted_scores']['f005']:.1f})" if ref else ""
            lines.append(f"| {item} | {mode} | {len(rs)} | {_mean(e0):.1f} -> {e_pre:.1f} -> {_mean(e1):.1f} "
                         f"| {100 * _mean(rec):.0f} % "
                         f"| {c} | {gt:.1f}{gt0} |")
    for mode in ("old", "new"):
        if allrec[mode]:
            lines.append(f"| **all** | {mode} | {len(allrec[mode])} | | **{100 * _mean(allrec[mode]):.0f} %** | | | |")
    lines += ["", "Mean view error (deg) of the perturbed runs against iterations (iteration 0: after stage 1):", "",
              "| iteration | " + " | ".join(m for m in ("old", "new") if curves[m]) + " |", "|---|---|---|"]
    its = sorted(set(curves["old"]) | set(curves["new"]))
    for it in its:
        lines.append(f"| {it} | " + " | ".join(f"{_mean(curves[m].get(it, [])):.1f}" for m in ("old", "new")
                                                 if curves[m]) + " |")
    return "\n".join(lines)


def summarise(sweep: str, path: Path) -> str:
    return {"table1": table1, "calib": calib, "calib-lr": calib_lr, "init": init, "iters": iters}[sweep](_rows(path))
