"""An experiment's results folder: the table (Markdown and JSON), per-mission results, learning
curves (Figure 16) and per-mission box plots (Figures 17-19), written after every row; and the
rows a cut run finished, read back so that `--resume` continues it."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from train.io.plots import new_figure, plot_learning_curve, save_figure
from train.nodes.evaluate import EvalResult

METRICS = ("reward", "health", "steps")
_TITLES = {"reward": "Reward", "health": "Health remaining", "steps": "Step count"}


def _fmt(x: float) -> str:
    return f"{x:.2f}" if abs(x) < 1e6 else f"{x:.3g}"


def table_markdown(rows: Sequence[Mapping[str, Any]], title: str | None = None) -> str:
    """Table 3's layout: per configuration reward, health and steps as max/min/mean, plus the
    training steps."""
    head = ["Configuration"] + [f"{_TITLES[m]} {s}" for m in METRICS for s in ("max", "min",
                                                                               "mean")]
    head.append("Training steps")
    lines = [] if title is None else [f"**{title}**", ""]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [str(r["configuration"])]
        for m in METRICS:
            cells += [_fmt(r[m][s]) for s in ("max", "min", "mean")]
        cells.append(f"{int(r.get('training_steps', 0)):,}" if r.get("training_steps") else "-")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def ordering_markdown(rows: Sequence[Mapping[str, Any]],
                      thesis: Mapping[str, float]) -> str:
    """Our mean rewards and ranks beside the thesis's (Table 3), and the claims of issue 5:
    which learned rows beat Manual and which beat Random."""
    ours = {r["configuration"]: r["reward"]["mean"] for r in rows}
    names = [n for n in ours if n in thesis]
    ours_rank = {n: i + 1 for i, n in enumerate(sorted(names, key=lambda n: -ours[n]))}
    thesis_rank = {n: i + 1 for i, n in enumerate(sorted(names, key=lambda n: -thesis[n]))}
    lines = ["| Configuration | our mean reward | our rank | thesis mean reward | thesis rank |",
             "|---|---|---|---|---|"]
    for n in names:
        lines.append(f"| {n} | {ours[n]:.1f} | {ours_rank[n]} | {thesis[n]:.1f} | "
                     f"{thesis_rank[n]} |")
    learned = [r for r in rows if r.get("training_steps")]
    out = "\n".join(lines) + "\n"
    for ref in ("Manual", "Random"):
        if ref in ours and learned:
            beat = [r["configuration"] for r in learned if r["reward"]["mean"] > ours[ref]]
            out += (f"\nLearned rows beating {ref} ({ours[ref]:.1f}): {len(beat)} of "
                    f"{len(learned)}" + (f" ({', '.join(beat)})" if beat else "") + ".\n")
    return out


def plot_curves(results: Sequence[Any], path: Path, window: int = 20) -> Path | None:
    """Figure 16: mission return during training against world ticks, one line per learned
    configuration (DQN and PPO in two panels)."""
    learned = [r for r in results if r.curve.get("env_steps")]
    if not learned:
        return None
    figure, ax = new_figure(11.0, 4.5)
    figure.clear()
    axes = figure.subplots(1, 2, sharey=True)
    for panel, kind in zip(axes, ("dqn", "ppo"), strict=True):
        for r in learned:
            if r.config.kind != kind:
                continue
            plot_learning_curve(np.asarray(r.curve["env_steps"]),
                                np.asarray(r.curve["mission_return"]), ax=panel,
                                label=r.config.name, window=window)
        panel.set_title(f"{kind.upper()} nodes: mission return while training")
        panel.set_xlabel("world ticks (all worlds)")
        if panel.get_legend_handles_labels()[0]:
            panel.legend(fontsize=7)
    axes[0].set_ylabel("mean mission return (Table 2 reward)")
    return save_figure(figure, path)


def plot_boxes(results: Sequence[Any], metric: str, path: Path) -> Path:
    """Figures 17-19: one box per configuration over its evaluation missions."""
    figure, ax = new_figure(max(6.0, 0.7 * len(results)), 4.5)
    data = [np.asarray(getattr(r.evaluation, metric), np.float64) for r in results]
    ax.boxplot(data, showmeans=True)
    ax.set_xticks(range(1, len(results) + 1), [r.config.name for r in results], rotation=60,
                  ha="right", fontsize=8)
    ax.set_ylabel(_TITLES[metric])
    ax.set_title(f"{_TITLES[metric]} over {len(data[0])} evaluation missions")
    ax.grid(axis="y", alpha=0.3)
    return save_figure(figure, path)


def write_results(out: Path, results: Sequence[Any], meta: Mapping[str, Any]) -> dict[str, Path]:
    """Write table.md, table.json, episodes.json and the figures into `out`."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = [r.row() for r in results]
    paths = {"table.json": out / "table.json", "table.md": out / "table.md",
             "episodes.json": out / "episodes.json"}
    paths["table.json"].write_text(json.dumps({**meta, "rows": rows}, indent=2) + "\n")
    note = ""
    if meta.get("command"):
        note = f"Made by `{meta['command']}`.\n\n"
    overrides = meta.get("overrides")
    if overrides is not None:
        note += f"Scenario `{meta.get('scenario')}` with overrides `{dict(overrides)}`.\n\n"
    paths["table.md"].write_text(note + table_markdown(rows, f"{meta.get('experiment')}: "
                                                             "evaluation over missions"))
    episodes = {r.config.name: {m: np.asarray(getattr(r.evaluation, m)).tolist()
                                for m in (*METRICS, "terminated")} for r in results}
    for r in results:
        if getattr(r, "types", None) is not None:
            episodes[r.config.name]["types"] = np.asarray(r.types).tolist()
    paths["episodes.json"].write_text(json.dumps(episodes) + "\n")
    paths["curves.json"] = out / "curves.json"
    paths["curves.json"].write_text(json.dumps({r.config.name: r.curve for r in results}) + "\n")
    curves = plot_curves(results, out / "learning_curves.png")
    if curves is not None:
        paths["learning_curves.png"] = curves
    for m in METRICS:
        paths[f"box_{m}.png"] = plot_boxes(results, m, out / f"box_{m}.png")
    return paths


def fight_row(config: Any, evaluation: EvalResult, training_steps: int = 0,
              train_seconds: float = 0.0) -> dict[str, Any]:
    """table.json's row of a fighting configuration (Experiments 1-3): its settings, the
    evaluation's summary, training ticks and time, and missions won."""
    manual = config.kind == "manual"
    return {"configuration": config.name, "kind": config.kind,
            "observation": None if manual else config.observation,
            "actions": None if manual else config.actions,
            **evaluation.summary(), "training_steps": int(training_steps),
            "train_seconds": round(float(train_seconds), 1),
            "kills": int(np.sum(evaluation.terminated & (evaluation.health > 0)))}


RESUME_IGNORES = ("command",)
"""table.json header fields that may differ between a cut run and the run resuming it."""


@dataclass
class StoredResult:
    """A row a previous run finished, read back from its results folder (duck-types the
    runners' results for `write_results`)."""

    config: Any
    evaluation: EvalResult
    stored_row: dict[str, Any]
    curve: dict[str, list[float]] = field(default_factory=dict)
    types: np.ndarray | None = None
    params: Any = None

    def row(self) -> dict[str, Any]:
        return self.stored_row


def finished_rows(out: Path, meta: Mapping[str, Any]) -> list[StoredResult]:
    """The rows of `out/table.json` (and their missions and curves), in order, when it was
    written with the same settings as `meta` (`RESUME_IGNORES` aside); [] when there is none.
    Refuses, naming the field, a folder written with other settings."""
    out = Path(out)
    table = out / "table.json"
    if not table.exists():
        return []
    try:
        saved = json.loads(table.read_text())
        episodes = json.loads((out / "episodes.json").read_text())
        curves_path = out / "curves.json"
        curves = json.loads(curves_path.read_text()) if curves_path.exists() else {}
    except (OSError, ValueError) as err:
        raise ValueError(f"--resume: cannot read the results in {out} ({err})") from None
    wanted = json.loads(json.dumps(dict(meta)))
    for name, value in wanted.items():
        if name not in RESUME_IGNORES and saved.get(name) != value:
            raise ValueError(f"--resume: {table} was written with {name}={saved.get(name)!r}, "
                             f"this run has {name}={value!r}; use another --out or the same "
                             "settings")
    done = []
    for row in saved.get("rows", []):
        name = row["configuration"]
        if name not in episodes:
            break
        e = episodes[name]
        evaluation = EvalResult(*(np.asarray(e[m], np.float64) for m in METRICS),
                                np.asarray(e["terminated"], bool))
        config = SimpleNamespace(name=name, kind=row.get("kind"))
        types = np.asarray(e["types"]) if "types" in e else None
        done.append(StoredResult(config, evaluation, row, curves.get(name, {}), types))
    return done


def resumed(out: Path, meta: Mapping[str, Any], names: Sequence[str], resume: bool
            ) -> list[StoredResult]:
    """The finished rows a run of the configurations `names` continues from: those of
    `finished_rows` when `resume`, else none. Refuses a folder whose rows are not the first of
    `names`, in order."""
    if not resume:
        return []
    done = finished_rows(out, meta)
    have = [r.config.name for r in done]
    if have != list(names[:len(have)]):
        raise ValueError(f"--resume: {Path(out) / 'table.json'} holds the rows {have}, which "
                         f"do not begin this run's {list(names)}")
    return done


__all__ = ["METRICS", "RESUME_IGNORES", "StoredResult", "fight_row", "finished_rows",
           "ordering_markdown",
           "plot_boxes", "plot_curves", "resumed", "table_markdown", "write_results"]
