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
from train.thesis import stats
from train.thesis.conclusions import conclusions_markdown, judge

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


def seeds_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """Per configuration: seeds, the mean over seeds of the mission means of reward and health
    with their 95% intervals (`train.thesis.stats`), missions won, and each seed's mean reward."""
    with_iv = [r for r in rows if "interval" in r]
    if not with_iv:
        return ""
    lines = ["", f"**Over seeds** ({stats.METHOD}, {int(stats.LEVEL * 100)}% intervals)", "",
             "| Configuration | Seeds | Reward mean [95% CI] | Health mean [95% CI] | "
             "Missions won | Reward per seed |", "|---|---|---|---|---|---|"]
    for r in with_iv:
        iv = r["interval"]
        missions = iv["reward"]["seeds"] * iv["reward"]["missions"]
        cells = [str(r["configuration"]), str(r["seeds"]),
                 _interval_text(iv["reward"]), _interval_text(iv["health"]),
                 f"{sum(r['per_seed']['won'])} / {missions}",
                 ", ".join(f"{x:.1f}" for x in r["per_seed"]["reward"])]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def validation_markdown(rows: Sequence[Mapping[str, Any]], digits: int = 1) -> str:
    """Per row that validated during training: its missions, when it validated and which
    update each seed's evaluated parameters come from (`train.nodes.validation`), the picked
    scores with `digits` decimals."""
    with_val = [r for r in rows if r.get("validation")]
    if not with_val:
        return ""
    retried = any("attempts" in r["validation"] for r in with_val)
    lines = ["", "**Parameters picked on validation missions** (each seed's best validation; "
             "the table plays them on the test missions)", "",
             "| Configuration | Validation missions | Validated after updates | "
             "Picked update per seed | Validation score per seed (picked) |"
             + (" Training runs per seed (kept) |" if retried else ""),
             "|---|---|---|---|---|" + ("---|" if retried else "")]
    for r in with_val:
        v = r["validation"]
        scores = np.asarray(v["scores"], np.float64)
        picked = [int(np.flatnonzero(np.asarray(v["updates"]) == u)[0])
                  for u in v["chosen_updates"]]
        cells = [str(r["configuration"]), str(v["missions"]),
                 ", ".join(str(u) for u in v["updates"]),
                 ", ".join(str(u) for u in v["chosen_updates"]),
                 ", ".join(f"{scores[k, i]:.{digits}f}" for i, k in enumerate(picked))]
        if retried:
            cells.append(", ".join(f"{n} ({k + 1})" for n, k in
                                   zip(v.get("attempts", []), v.get("kept_attempt", []),
                                       strict=True)) or "-")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _interval_text(iv: Mapping[str, float]) -> str:
    return f"{iv['mean']:.2f} [{iv['low']:.2f}, {iv['high']:.2f}]"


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
    configuration (DQN and PPO in two panels); a row of several seeds is their mean with the
    band from the lowest to the highest seed. Dots: a row's validations (mean over seeds)."""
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
            plot_learning_curve(np.asarray(r.curve["env_steps"]), curve_returns(r.curve),
                                ax=panel, label=r.config.name, window=window)
            validation = r.row().get("validation")
            if validation:
                line = panel.get_lines()[-1]
                panel.plot(validation["env_steps"], np.mean(validation["scores"], axis=1), "o",
                           color=line.get_color(), markersize=4)
        panel.set_title(f"{kind.upper()} nodes: mission return while training")
        panel.set_xlabel("world ticks (all worlds)")
        if panel.get_legend_handles_labels()[0]:
            panel.legend(fontsize=7)
    axes[0].set_ylabel("mean mission return (Table 2 reward)")
    return save_figure(figure, path)


def curve_returns(curve: Mapping[str, Any]) -> np.ndarray:
    """A curve's returns: (T,) for one seed, (seeds, T) (NaN where a seed has no point) for a
    curve of `merge_curves`."""
    if "per_seed" in curve:
        return np.array([[np.nan if x is None else x for x in seed] for seed in curve["per_seed"]],
                        np.float64)
    return np.asarray(curve["mission_return"], np.float64)


def merge_curves(curves: Sequence[Mapping[str, Sequence[float]]]) -> dict[str, Any]:
    """Seeds' curves ({"env_steps", "mission_return"}, each seed's own points) as one: the
    union of their steps, the mean over seeds that have a point there, and "per_seed" (None
    where a seed has none). One curve comes back as it is."""
    curves = [c for c in curves if c.get("env_steps")]
    if len(curves) <= 1:
        return dict(curves[0]) if curves else {}
    steps = sorted({float(x) for c in curves for x in c["env_steps"]})
    index = {x: i for i, x in enumerate(steps)}
    grid = np.full((len(curves), len(steps)), np.nan)
    for row, c in zip(grid, curves, strict=True):
        for x, y in zip(c["env_steps"], c["mission_return"], strict=True):
            row[index[float(x)]] = y
    mean = np.nanmean(grid, axis=0)
    return {"env_steps": steps, "mission_return": mean.tolist(),
            "per_seed": [[None if np.isnan(y) else float(y) for y in row] for row in grid]}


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


def plot_intervals(rows: Sequence[Mapping[str, Any]], metric: str, path: Path) -> Path | None:
    """From table.json's rows alone: per configuration each seed's mean (dots) and the mean
    over seeds with its 95% interval (bar); None when no row has an interval."""
    rows = [r for r in rows if metric in r.get("interval", {})]
    if not rows:
        return None
    figure, ax = new_figure(max(6.0, 0.8 * len(rows)), 4.5)
    for i, r in enumerate(rows):
        iv = r["interval"][metric]
        per_seed = np.asarray(r["per_seed"][metric], np.float64)
        ax.plot(np.full(len(per_seed), i) + np.linspace(-0.15, 0.15, len(per_seed)), per_seed,
                "o", color="0.6", markersize=4, label="one seed" if i == 0 else None)
        ax.errorbar([i], [iv["mean"]], yerr=[[iv["mean"] - iv["low"]], [iv["high"] - iv["mean"]]],
                    fmt="s", color="C0", capsize=6, label="mean, 95% interval" if i == 0 else None)
    ax.set_xticks(range(len(rows)), [str(r["configuration"]) for r in rows], rotation=60,
                  ha="right", fontsize=8)
    ax.set_ylabel(_TITLES[metric])
    ax.set_title(f"{_TITLES[metric]}: mean over missions, per seed and over seeds")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=7)
    return save_figure(figure, path)


def plot_stored_curves(rows: Sequence[Mapping[str, Any]], curves: Mapping[str, Any],
                       path: Path) -> Path | None:
    """`plot_curves` from a results folder's table.json rows and curves.json (no runs)."""
    by_name = {r["configuration"]: r for r in rows}
    results = [SimpleNamespace(config=SimpleNamespace(name=n, kind=by_name[n].get("kind")),
                               curve=c, row=lambda r=by_name[n]: r)
               for n, c in curves.items() if n in by_name]
    return plot_curves(results, path)


def table_json_markdown(table: Mapping[str, Any]) -> str:
    """A table.json (its rows and conclusions) as table.md's tables, without the missions."""
    rows = table["rows"]
    return (table_markdown(rows, f"{table.get('experiment')}: evaluation over missions")
            + seeds_markdown(rows) + validation_markdown(rows)
            + conclusions_markdown(table.get("conclusions", [])))


def write_results(out: Path, results: Sequence[Any], meta: Mapping[str, Any]) -> dict[str, Path]:
    """Write table.md, table.json, episodes.json and the figures into `out`."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = [r.row() for r in results]
    conclusions = judge(str(meta.get("experiment")), rows)
    paths = {"table.json": out / "table.json", "table.md": out / "table.md",
             "episodes.json": out / "episodes.json"}
    paths["table.json"].write_text(json.dumps({**meta, "rows": rows,
                                               "conclusions": conclusions}, indent=2) + "\n")
    note = ""
    if meta.get("command"):
        note = f"Made by `{meta['command']}`.\n\n"
    overrides = meta.get("overrides")
    if overrides is not None:
        note += f"Scenario `{meta.get('scenario')}` with overrides `{dict(overrides)}`.\n\n"
    paths["table.md"].write_text(note + table_json_markdown({**meta, "rows": rows,
                                                             "conclusions": conclusions}))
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
              train_seconds: float = 0.0, seeds: int = 1,
              validation: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """table.json's row of a fighting configuration (Experiments 1-3): its settings, the
    evaluation's summary over all missions of all `seeds` (pooled seed-major), training ticks
    and time, missions won, and per seed and with intervals (`train.thesis.stats`); with
    `validation` (`exp1.validation_json`), how each seed's evaluated parameters were picked."""
    manual = config.kind == "manual"
    won = evaluation.terminated & (evaluation.health > 0)
    extra = {} if validation is None else {"validation": dict(validation)}
    return {"configuration": config.name, "kind": config.kind,
            "observation": None if manual else config.observation,
            "actions": None if manual else config.actions,
            **evaluation.summary(), "training_steps": int(training_steps),
            "train_seconds": round(float(train_seconds), 1),
            "kills": int(np.sum(won)),
            **stats.row_statistics({m: getattr(evaluation, m) for m in METRICS}, won, seeds),
            **extra}


def results_markdown(command: str, folders: Mapping[str, Path]) -> str:
    """docs/results.md: the command, then each experiment's table.md (its tables and
    conclusions) from its results folder, and a count of the conclusions' verdicts."""
    parts = ["# Results of every experiment, over seeds", "",
             f"Made by `{command}`. Each experiment's folder holds its figures and per-mission "
             "results; its `table.json` (committed under `results/<experiment>/`) holds the "
             "rows, intervals and conclusions below.", ""]
    for name, folder in folders.items():
        table = Path(folder) / "table.md"
        parts += [f"## {name}", ""]
        parts.append(table.read_text() if table.exists() else f"({table} was not written)\n")
        data = Path(folder) / "table.json"
        if data.exists():
            verdicts = [c["verdict"] for c in json.loads(data.read_text()).get("conclusions", [])]
            if verdicts:
                counts = ", ".join(f"{verdicts.count(v)} {v}" for v in
                                   ("holds", "does not hold", "inconclusive"))
                parts += ["", f"Conclusions of {name}: {counts}.", ""]
    return "\n".join(parts).rstrip() + "\n"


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

    @property
    def seeds(self) -> int:
        return int(self.stored_row.get("seeds", 1))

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


__all__ = ["METRICS", "RESUME_IGNORES", "StoredResult", "curve_returns", "fight_row",
           "finished_rows", "merge_curves", "ordering_markdown", "plot_boxes", "plot_curves",
           "plot_intervals", "plot_stored_curves", "table_json_markdown",
           "results_markdown", "resumed", "seeds_markdown", "table_markdown", "validation_markdown",
           "write_results"]
