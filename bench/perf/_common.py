"""Shared by the timing scripts (run by path, e.g. ``python bench/perf/align.py``; not installed)."""

from __future__ import annotations

import json
import os
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
#: ../shared/data next to the repository, or $SVRBENCH_SHARED_DATA (as tests/conftest.py)
SHARED_DATA = Path(os.environ.get("SVRBENCH_SHARED_DATA", REPO.parent / "shared" / "data"))
RESULTS = Path(__file__).resolve().with_name("results")


def publish(name: str, lines: list[str]) -> str:
    """``lines`` as one Markdown text: printed and written to ``RESULTS/name``; the text."""
    text = "\n".join(lines) + "\n"
    print(text)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / name).write_text(text)
    return text


def emit(row: dict, out: str | None) -> None:
    """``row`` as one JSON line: printed, and appended to the file ``out`` when given."""
    line = json.dumps(row)
    print(line)
    if out:
        with open(out, "a") as fh:
            fh.write(line + "\n")
