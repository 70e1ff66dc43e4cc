"""The thesis's conclusions per experiment, each judged from a results table's intervals.

    conclusions = judge("exp1", rows)   # [{"claim", "verdict", "evidence"}, ...]

A claim is written from the thesis's text (its discussion sections 4.3, 5.3 and 6.3), never from
our results. It is built from comparisons of two rows on one metric, judged on the rows'
bootstrap intervals (`train.thesis.stats`, in each row's "interval"): "a above b" holds when a's
interval lies wholly above b's, does not hold when wholly below, and is inconclusive when the
intervals overlap. "At least as good" claims are judged the same way (an overlap cannot show
either). Comparisons combine with `every` (all hold; any failing fails), `most` (more than half
hold; does not hold when too few could) and `some` (one holds; all failing fails). A claim naming
a row the table lacks (a run with `--only`) is left out.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

HOLDS, FAILS, INCONCLUSIVE = "holds", "does not hold", "inconclusive"
VERDICTS = (HOLDS, FAILS, INCONCLUSIVE)


class ConclusionError(ValueError):
    """A table row without the interval a claim needs."""


Table = Mapping[str, Mapping[str, Any]]
Judgement = tuple[str, list[str]]  # verdict, evidence lines


def _interval(table: Table, name: str, metric: str) -> Mapping[str, float]:
    row = table[name]
    try:
        return row["interval"][metric]
    except KeyError:
        raise ConclusionError(f"row {name!r} has no interval for {metric!r} (rows need "
                              "'interval' from train.thesis.stats.row_statistics)") from None


def _text(name: str, metric: str, i: Mapping[str, float]) -> str:
    seeds = f"{i['seeds']} seed" + ("s" if i["seeds"] != 1 else "")
    return f"{name} {metric} {i['mean']:.2f} [{i['low']:.2f}, {i['high']:.2f}] ({seeds})"


@dataclass(frozen=True)
class Above:
    """Row `a` above row `b` on `metric` (below, with `lower=True`)."""

    a: str
    b: str
    metric: str = "reward"
    lower: bool = False

    def rows(self) -> set[str]:
        return {self.a, self.b}

    def judge(self, table: Table) -> Judgement:
        ia, ib = _interval(table, self.a, self.metric), _interval(table, self.b, self.metric)
        if self.lower:
            ia, ib = ({k: -v if k in ("mean", "low", "high") else v for k, v in i.items()}
                      for i in (ia, ib))
            ia, ib = ({**i, "low": i["high"], "high": i["low"]} for i in (ia, ib))
        if ia["low"] > ib["high"]:
            verdict = HOLDS
        elif ia["high"] < ib["low"]:
            verdict = FAILS
        else:
            verdict = INCONCLUSIVE
        ta = _text(self.a, self.metric, _interval(table, self.a, self.metric))
        tb = _text(self.b, self.metric, _interval(table, self.b, self.metric))
        word = "below" if self.lower else "above"
        return verdict, [f"{ta} {word} {tb}: {verdict}"]


@dataclass(frozen=True)
class Combine:
    """`every`, `most` or `some` of several comparisons."""

    how: str
    parts: tuple[Any, ...]

    def rows(self) -> set[str]:
        return set().union(*(p.rows() for p in self.parts))

    def judge(self, table: Table) -> Judgement:
        judged = [p.judge(table) for p in self.parts]
        verdicts = [v for v, _ in judged]
        evidence = [e for _, lines in judged for e in lines]
        n, held, failed = len(verdicts), verdicts.count(HOLDS), verdicts.count(FAILS)
        if self.how == "every":
            verdict = FAILS if failed else HOLDS if held == n else INCONCLUSIVE
        elif self.how == "some":
            verdict = HOLDS if held else FAILS if failed == n else INCONCLUSIVE
        else:  # most: more than half
            verdict = (HOLDS if held > n / 2 else FAILS if n - failed <= n / 2
                       else INCONCLUSIVE)
        summary = f"{self.how}: {held} of {n} hold, {failed} do not"
        return verdict, [summary, *evidence]


def every(*parts: Any) -> Combine:
    return Combine("every", tuple(parts))


def most(*parts: Any) -> Combine:
    return Combine("most", tuple(parts))


def some(*parts: Any) -> Combine:
    return Combine("some", tuple(parts))


@dataclass(frozen=True)
class Claim:
    """A sentence of the thesis (`where` it says so) and the comparisons that test it.
    `check` may be a function of the table's row names (for claims over "every learned row")."""

    text: str
    where: str
    check: Any | Callable[[Sequence[str]], Any]


def _learned(names: Sequence[str], table: Table) -> list[str]:
    return [n for n in names if table[n].get("training_steps")
            or table[n].get("kind") in ("dqn", "ppo", "reuse", "combined")]


EXP1_PAIRS = (("DQN 5 obs", "DQN"), ("PPO 5 obs", "PPO"),
              ("DQN 4 obs continuous", "DQN continuous"),
              ("PPO 4 obs continuous", "PPO continuous"))

CLAIMS: dict[str, tuple[Claim, ...]] = {
    "exp1": (
        Claim("Most configurations learn behaviours that improve over the untrained (Random) "
              "agent", "4.3",
              lambda t: most(*(Above(n, "Random") for n in _learned(list(t), t)))),
        Claim("DQN 5 obs surpasses the manually designed agent", "4.3",
              Above("DQN 5 obs", "Manual")),
        Claim("DQN 4 obs continuous surpasses the manually designed agent", "4.3",
              Above("DQN 4 obs continuous", "Manual")),
        *(Claim(f"Additional observations improve performance: {a} above {b}", "4.3",
                Above(a, b)) for a, b in EXP1_PAIRS),
        Claim("The best rewards are achieved by the two DQN models with 5 and 4 observations "
              "(DQN 5 obs, DQN 4 obs continuous above every other configuration)", "4.3",
              lambda t: every(*(Above(a, n) for a in ("DQN 5 obs", "DQN 4 obs continuous")
                                for n in t if n not in ("DQN 5 obs", "DQN 4 obs continuous")))),
        Claim("PPO multi does not achieve results as good as the configurations with the "
              "additional observations (DQN 5 obs, DQN 4 obs continuous)", "4.3",
              every(Above("DQN 5 obs", "PPO multi"),
                    Above("DQN 4 obs continuous", "PPO multi"))),
    ),
    "exp2": (
        Claim("All configurations learn a meaningful behaviour (every learned row above "
              "Random)", "5.3",
              lambda t: every(*(Above(n, "Random") for n in _learned(list(t), t)))),
        Claim("The learned control-flow node reaches the manual agent (Table 4: DQN and "
              "DQN+turn at least Manual's reward)", "5.2, Table 4",
              every(Above("DQN", "Manual"), Above("DQN+turn", "Manual"))),
        Claim("The reused Experiment 1 policy works in the modified actions without retraining "
              "(DQN+reuse and DQN+reuse+turn above Random)", "5.3",
              every(Above("DQN+reuse", "Random"), Above("DQN+reuse+turn", "Random"))),
        Claim("The reused policy also reaches the manual agent (Table 4)", "Table 4",
              every(Above("DQN+reuse", "Manual"), Above("DQN+reuse+turn", "Manual"))),
        Claim("The newly trained models get better results than the reused ones (DQN above "
              "DQN+reuse, DQN+turn above DQN+reuse+turn)", "5.3",
              every(Above("DQN", "DQN+reuse"), Above("DQN+turn", "DQN+reuse+turn"))),
    ),
    "exp3": (
        Claim("Type-specific models are at least as effective as one shared model without type "
              "information (2 types and 3 types at least No type info's reward; Q5)", "6.1, 6.3",
              every(Above("2 types", "No type info"), Above("3 types", "No type info"))),
        Claim("Type-specific models are as effective as one model observing the type (2 types "
              "and 3 types at least Observation's reward; Q5)", "6.3",
              every(Above("2 types", "Observation"), Above("3 types", "Observation"))),
        Claim("The 2 types policy has the best overall results among the trained "
              "configurations (health)", "6.3",
              every(*(Above("2 types", n, "health") for n in ("3 types", "No type info",
                                                             "Observation")))),
        Claim("No type info dies most often (lowest health)", "6.3",
              every(*(Above(n, "No type info", "health") for n in ("2 types", "3 types",
                                                                  "Observation")))),
        Claim("Combined gives the best results with respect to health", "6.3",
              lambda t: every(*(Above("Combined", n, "health") for n in t if n != "Combined"))),
        Claim("Combined loses out on mean reward against the other type-aware policies "
              "(below 2 types, 3 types and Observation)", "6.3",
              every(*(Above("Combined", n, lower=True) for n in ("2 types", "3 types",
                                                                 "Observation")))),
    ),
    "exp4": (  # rows named "<configuration> <house>" (exp4.row_name)
        Claim("The manual agent builds the walls-only house but fails the house with its roof "
              "(Manual's finished fraction higher on the walls than with the roof)",
              "7, Table 8", Above("Manual walls", "Manual roof", "finished")),
        Claim("With the roof, only the learned agent finishes (Learned above Manual, finished "
              "fraction, roof)", "7, Table 8", Above("Learned roof", "Manual roof", "finished")),
        Claim("On the walls the learned agent is slower than the manual one (Learned's steps "
              "per mission above Manual's, an unfinished mission counting the limit)",
              "7, Table 8", Above("Learned walls", "Manual walls", "steps")),
    ),
    "appendix_a": (  # rows named by regime (appendix_a.REGIMES)
        Claim("Nested learning nodes do not learn when trained at the same time, but do when "
              "the lower nodes are trained first (staged above together_tick, missions "
              "finished)", "8, Appendix A, Q6", Above("staged", "together_tick", "finished")),
        Claim("The options framework can deal with learning nodes nested in the sub-trees of "
              "a learning node (together_option above together_tick, missions finished)",
              "8, Q6", Above("together_option", "together_tick", "finished")),
    ),
}
"""Each experiment's claims, in the order the thesis makes them."""


def judge(experiment: str, rows: Sequence[Mapping[str, Any]],
          claims: Mapping[str, Sequence[Claim]] = CLAIMS) -> list[dict[str, str]]:
    """Every claim of `experiment` whose rows are all in `rows` (table.json rows with
    "interval"), as {"claim", "verdict", "evidence"}. An experiment without claims gives []."""
    table = {r["configuration"]: r for r in rows}
    out = []
    for claim in claims.get(experiment, ()):
        check = claim.check(table) if callable(claim.check) else claim.check
        if not check.rows() or not check.rows() <= set(table):
            continue
        if isinstance(check, Combine) and not check.parts:
            continue
        verdict, evidence = check.judge(table)
        out.append({"claim": claim.text, "where": f"thesis {claim.where}", "verdict": verdict,
                    "evidence": "; ".join(evidence)})
    return out


def conclusions_markdown(conclusions: Sequence[Mapping[str, str]]) -> str:
    """The conclusions as table.md's closing section."""
    if not conclusions:
        return ""
    lines = ["", "**The thesis's conclusions, judged on the intervals** (holds: intervals "
             "apart the claimed way; does not hold: apart the other way; inconclusive: they "
             "overlap)", "", "| Claim | Verdict | Evidence |", "|---|---|---|"]
    for c in conclusions:
        lines.append(f"| {c['claim']} ({c.get('where', '')}) | **{c['verdict']}** | "
                     f"{c['evidence']} |")
    return "\n".join(lines) + "\n"


__all__ = ["CLAIMS", "FAILS", "HOLDS", "INCONCLUSIVE", "VERDICTS", "Above", "Claim",
           "Combine", "ConclusionError", "conclusions_markdown", "every", "judge", "most",
           "some"]
