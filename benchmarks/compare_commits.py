"""Run benchmarks of this checkout and of an earlier commit side by side, in alternating rounds.

    python benchmarks/compare_commits.py --base cb750f5 --bench tick train train_tree --rounds 2

Each benchmark script runs with `--quick` in a git worktree of `--base` and in a worktree of
HEAD (so neither run touches this checkout's BENCHMARKS.md), base then head, `--rounds` times,
all in one window; every number in each script's final JSON line is reported as the median over
rounds for both, with their ratio (head / base). The table goes into BENCHMARKS.md's
`compare_commits` section.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import _report

ROOT = Path(__file__).resolve().parent.parent
EXTRA_ARGS = {"sim": ["--no-write", "--no-craftax"], "train_tree": ["--no-write"]}


def worktree(rev: str, where: Path) -> Path:
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "-f", "--detach", str(where), rev],
                   check=True, capture_output=True)
    return where


def run(tree: Path, bench: str) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    cmd = [sys.executable, str(tree / "benchmarks" / f"{bench}.py"), "--quick",
           *EXTRA_ARGS.get(bench, [])]
    out = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True, timeout=1800)
    if out.returncode != 0:
        raise RuntimeError(f"{bench} in {tree} failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def numbers(result: dict, prefix: str = "") -> dict[str, float]:
    flat = {}
    for key, value in result.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(numbers(value, name + "."))
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            flat[name] = float(value)
    return flat


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--base", required=True, help="the earlier commit")
    ap.add_argument("--bench", nargs="+", default=["tick", "train", "train_tree"])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    base_rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", args.base],
                              check=True, capture_output=True, text=True).stdout.strip()
    head_rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                              check=True, capture_output=True, text=True).stdout.strip()
    tmp = Path(tempfile.mkdtemp(prefix="compare_commits_"))
    trees = {"base": worktree(base_rev, tmp / "base"), "head": worktree(head_rev, tmp / "head")}
    runs: dict[str, dict[str, list[dict[str, float]]]] = {}
    try:
        for r in range(args.rounds):
            for bench in args.bench:
                for side in ("base", "head"):
                    print(f"round {r + 1}: {bench} at {side}", flush=True)
                    runs.setdefault(bench, {}).setdefault(side, []).append(
                        numbers(run(trees[side], bench)))
    finally:
        for tree in trees.values():
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)],
                           capture_output=True)
    lines = [f"`{head_rev}` (head) against `{base_rev}` (base), {args.rounds} alternating rounds "
             "of each `--quick` benchmark in one window; medians over rounds, ratio head / base.",
             "", "| benchmark | figure | base | head | head / base |", "|---|---|---|---|---|"]
    table = {}
    for bench, sides in runs.items():
        keys = sorted(set(sides["base"][0]) & set(sides["head"][0]))
        for key in keys:
            b = statistics.median(x[key] for x in sides["base"] if key in x)
            h = statistics.median(x[key] for x in sides["head"] if key in x)
            ratio = h / b if b else float("nan")
            table[f"{bench}.{key}"] = {"base": b, "head": h, "ratio": ratio}
            lines.append(f"| {bench} | {key} | {b:.4g} | {h:.4g} | {ratio:.3f} |")
    print("\n".join(lines))
    if not args.no_write:
        _report.write_section("compare_commits", "## Redesign check: this commit against an "
                              "earlier one\n\n" + "\n".join(lines))
    _report.emit({"bench": "compare_commits", "base": base_rev, "head": head_rev,
                  "figures": table})


if __name__ == "__main__":
    main()
