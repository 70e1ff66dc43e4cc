"""Table 3 across seeds: mean reward per configuration in each Experiment 1 run, their mean, and
how many runs beat Manual and Random (each run against its own Manual and Random rows).

    python benchmarks/exp1_seeds.py --run results/exp1_q1,results/exp1_q2,results/exp1_q3 \\
        --run results/exp1_all_seed1 --run results/exp1_all_seed2

A run is one or more results folders (comma-separated) whose `table.json` rows together make one
table; a configuration present in several folders of a run takes the last.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def run_rewards(folders: str) -> dict[str, float]:
    """{configuration: mean reward} over the folders of one run."""
    out: dict[str, float] = {}
    for folder in folders.split(","):
        table = json.loads((Path(folder) / "table.json").read_text())
        for row in table["rows"]:
            out[row["configuration"]] = float(row["reward"]["mean"])
    return out


def seeds_markdown(runs: list[dict[str, float]]) -> str:
    names = list(dict.fromkeys(n for r in runs for n in r))
    head = ("| Configuration | " + " | ".join(f"run {i + 1}" for i in range(len(runs)))
            + " | mean | beats Manual | beats Random |")
    lines = [head, "|" + "---|" * (len(runs) + 4)]
    for name in names:
        values = [r.get(name) for r in runs]
        present = [v for v in values if v is not None]
        if name in ("Manual", "Random", "Random multi"):
            manual = random = "-"
        else:
            manual = sum(v > r["Manual"] for v, r in zip(values, runs) if v is not None)
            random = sum(v > r["Random"] for v, r in zip(values, runs) if v is not None)
            manual, random = f"{manual}/{len(present)}", f"{random}/{len(present)}"
        cells = " | ".join("-" if v is None else f"{v:.1f}" for v in values)
        mean = sum(present) / len(present)
        lines.append(f"| {name} | {cells} | {mean:.1f} | {manual} | {random} |")
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run", action="append", required=True,
                   help="comma-separated results folders making one run (repeat per run)")
    args = p.parse_args()
    print(seeds_markdown([run_rewards(r) for r in args.run]))


if __name__ == "__main__":
    main()
