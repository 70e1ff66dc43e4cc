"""Turn an experiment's results folder into its BENCHMARKS.md section.

    python benchmarks/experiment_section.py results/exp1          # writes section 'exp1'
    python benchmarks/experiment_section.py results/exp3 --note "..." --print

Reads the folder's `table.json` (written by `jaxbt experiment NAME`, which names the experiment
and the command that made it) and, for Experiment 3, `per_type.md`; the section holds the table,
the comparison with the thesis's numbers and the command. The library never writes BENCHMARKS.md:
this script does.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import _report  # noqa: E402

TITLES = {"exp1": "Experiment 1 (Table 3)", "exp2": "Experiment 2 (Table 4)",
          "exp3": "Experiment 3 (Table 5)"}


def section(out: Path, note: str = "") -> tuple[str, str]:
    """(experiment name, the section's Markdown) of a results folder."""
    from train.thesis import exp1, exp2, exp3
    from train.thesis.report import ordering_markdown, table_markdown

    meta = json.loads((out / "table.json").read_text())
    experiment, rows = meta["experiment"], meta["rows"]
    if experiment not in TITLES:
        raise SystemExit(f"{out}: unknown experiment {experiment!r}; known: {sorted(TITLES)}")
    md = f"## {TITLES[experiment]}, `{meta.get('command')}`\n\n"
    if experiment == "exp1":
        md += (f"Arena `skeleton_arena` with overrides `{meta.get('overrides')}`; budget "
               f"`{meta.get('budget')}`.\n\n" + table_markdown(rows) + "\n"
               + ordering_markdown(rows, exp1.THESIS_MEAN_REWARD))
    else:
        claims = (exp2 if experiment == "exp2" else exp3).claims_markdown(rows)
        md += (f"Scenario `{meta.get('scenario')}` with overrides `{meta.get('overrides')}`; "
               f"budget `{meta.get('budget')}`; node training `{meta.get('node_training')}`."
               "\n\n" + table_markdown(rows) + "\n" + claims)
    if experiment == "exp3":
        md += (f"\nMission sampling: {meta.get('sampling')}, type weights "
               f"{meta.get('type_weights')} (Manual's mean mission lengths "
               f"{meta.get('manual_mission_length')}).\n\n" + (out / "per_type.md").read_text())
    if note:
        md += "\n" + note.strip() + "\n"
    return experiment, md


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", type=Path, help="a results folder (with table.json)")
    parser.add_argument("--note", default="", help="a paragraph appended to the section")
    parser.add_argument("--print", action="store_true",
                        help="print the section instead of writing BENCHMARKS.md")
    args = parser.parse_args()
    experiment, md = section(args.results, args.note)
    if args.print:
        print(md)
    else:
        _report.write_section(experiment, md)
        print(f"wrote the {experiment} section of {_report.BENCHMARKS_MD}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
