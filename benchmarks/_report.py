"""Shared plumbing for benchmarks: timing medians, the final JSON line, BENCHMARKS.md sections."""

from __future__ import annotations

import json
import platform
import re
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

BENCHMARKS_MD = Path(__file__).resolve().parent.parent / "BENCHMARKS.md"


def median_seconds(fn: Callable[[], object], repeats: int = 5) -> float:
    """Median wall time of `fn()` over `repeats` calls (warm it up first to leave out compiling)."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def machine() -> str:
    """A one-line description of where the numbers were taken."""
    import os

    cpu = platform.processor() or platform.machine()
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def write_section(name: str, markdown: str) -> None:
    """Replace (or append) the `name` section of BENCHMARKS.md, leaving other sections alone."""
    begin, end = f"<!-- bench:{name} -->", f"<!-- /bench:{name} -->"
    command = " ".join(["python", *sys.argv])
    block = f"{begin}\n{markdown.rstrip()}\n\nProduced by `{command}` on {machine()}.\n{end}"
    header = (
        "# Benchmarks\n\nMedians of repeated runs; ratios are against the peer measured in the"
        " same run.\n"
    )
    text = BENCHMARKS_MD.read_text() if BENCHMARKS_MD.exists() else header
    pattern = re.compile(re.escape(begin) + ".*?" + re.escape(end), re.S)
    if pattern.search(text):
        text = pattern.sub(lambda _: block, text)
    else:
        text = text.rstrip() + "\n\n" + block + "\n"
    tmp = BENCHMARKS_MD.with_suffix(".md.tmp")
    tmp.write_text(text)
    tmp.replace(BENCHMARKS_MD)


def emit(result: dict) -> None:
    """Print the benchmark's final JSON line (the last line of its output)."""
    print(json.dumps(result, sort_keys=False), flush=True)
