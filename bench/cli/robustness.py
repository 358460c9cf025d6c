"""``svrbench robustness SWEEP.toml``: run a robustness sweep (a run config plus a ``[robustness]`` table,
:mod:`svrbench.bench.harness.sweep`) and write its degradation curves: ``<out>/robustness.md`` (values per level
with n, and the area under each curve divided by the swept range) and ``<out>/robustness.png``."""

from __future__ import annotations

from pathlib import Path


def add_arguments(p) -> None:
    p.add_argument("sweep", help="sweep file (TOML: a run config plus [robustness] kind = [levels])")
    p.add_argument("--executor", choices=("pool", "process", "inline"), default="pool", help="where tasks run")
    p.add_argument("--metrics", default=None, help="columns of the curves (comma-separated base names; default all)")
    p.add_argument("--retry-failed", action="store_true", help="recompute records whose status is not ok")
    p.add_argument("--quiet", action="store_true", help="no progress lines")


def run(args) -> int:
    from svrbench.bench.harness.sweep import load_sweep, run_sweep
    from svrbench.reports.robustness import curves, figure, to_markdown

    levels = load_sweep(args.sweep)
    for d in run_sweep(levels, args.executor, progress=not args.quiet, retry_failed=args.retry_failed):
        counts = ", ".join(f"{k} {v}" for k, v in sorted(d["counts"].items())) or "nothing to compute"
        print(f"{d['kind']} = {d['level']:g}: {d['out']}: {counts}; wall {d['wall_s']:.1f} s")
    out = Path(str(levels[0].out)).parent.parent
    metrics = [m.strip() for m in args.metrics.split(",")] if args.metrics else None
    notes: list[str] = []
    cs = curves([(lv.kind, lv.level, Path(str(lv.out))) for lv in levels], metrics, notes)
    text = to_markdown(cs) + "".join(f"\n{n}" for n in notes)
    (out / "robustness.md").write_text(text, encoding="utf-8")
    fig = figure(cs, out / "robustness.png")
    print(text)
    print(f"wrote {out / 'robustness.md'}" + (f" and {fig}" if fig else ""))
    return 0
