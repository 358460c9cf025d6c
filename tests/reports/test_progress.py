"""bench.core.progress: plain lines off a terminal (per step, every k, or one summary), a tqdm bar on one."""

from __future__ import annotations

import io
import re

from svrbench.bench.core.progress import Progress, progress


def test_lines_without_a_terminal():
    s = io.StringIO()
    assert list(progress(["a", "b", "c"], "job", 3, stream=s)) == ["a", "b", "c"]
    lines = s.getvalue().splitlines()
    assert [re.sub(r" \(elapsed.*", "", x) for x in lines] == ["job [1/3] a", "job [2/3] b", "job [3/3] c"]
    assert "ETA" in lines[0] and "ETA" not in lines[2]  # no ETA once done
    s = io.StringIO()
    with Progress(10, "it", stream=s, every=4) as p:
        for _ in range(10):
            p.step()
    assert [x.split(" (")[0] for x in s.getvalue().splitlines()] == ["it [4/10]", "it [8/10]", "it [10/10]"]
    s = io.StringIO()
    with Progress(5, "adapt", stream=s, every=0) as p:
        for _ in range(3):
            p.step()
    assert s.getvalue().count("\n") == 1 and s.getvalue().startswith("adapt [3/5]")  # stopped early: said


def test_bar_on_a_terminal():
    s = io.StringIO()
    with Progress(4, "run", stream=s, tty=True) as p:
        for i in range(4):
            p.step(f"task {i}")
    out = s.getvalue()
    assert "run: 100%" in out and "4/4" in out and "\n" not in out.rstrip("\n").split("\r")[-1]
