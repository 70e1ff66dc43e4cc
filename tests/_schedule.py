"""`--dist loadfile` with the costliest work first, and one work unit per notebook.

xdist's loadfile hands out files by test count, so a few files of few slow tests (the notebooks,
the simulator adapters) come last and one worker finishes minutes after the other. This
scheduler keeps a file's tests on one worker (module fixtures still compile once), runs each
notebook as its own unit (each has its own kernel, nothing is shared), and always hands out the
unit with the largest estimated cost next (longest-first greedy balancing over 2 workers).
"""

from __future__ import annotations

from xdist.scheduler import LoadFileScheduling

NOTEBOOK_FILE = "tests/test_notebooks.py"

# Rough seconds per unit on a cold compilation cache (from `--durations` runs, Dec 2026); units
# not listed are estimated by their test count. Only the order matters.
ESTIMATED_SECONDS = {
    "tests/train/test_cartpole.py": 560.0,
    "tests/train/test_probes.py": 450.0,
    f"{NOTEBOOK_FILE}::test_notebook_runs[06_house]": 300.0,
    "tests/sims/test_adapters.py": 290.0,
    f"{NOTEBOOK_FILE}::test_notebook_runs[05_type_specific]": 230.0,
    "tests/train/test_run.py": 170.0,
    f"{NOTEBOOK_FILE}::test_notebook_runs[07_nested]": 165.0,
    "tests/train/test_tree_learning.py": 145.0,
    "tests/train/test_redesign_behaviour.py": 140.0,
    "tests/train/test_policies.py": 130.0,
    "tests/sims/test_house.py": 130.0,
    "tests/train/test_experiments.py": 125.0,
    "tests/sims/test_invariants.py": 110.0,
    f"{NOTEBOOK_FILE}::test_notebook_runs[03_execution_node]": 105.0,
    f"{NOTEBOOK_FILE}::test_notebook_runs[04_control_flow_node]": 100.0,
    "tests/train/test_exp4.py": 110.0,
    "tests/sims/test_scenarios.py": 80.0,
    "tests/train/test_losses.py": 70.0,
    "tests/train/test_thesis_trees.py": 70.0,
    "tests/train/test_exp2.py": 60.0,
    "tests/train/test_validation.py": 60.0,
    "tests/jaxbt/test_patterns.py": 55.0,
    "tests/test_packaging.py": 50.0,
    "tests/sims/test_combat.py": 45.0,
    f"{NOTEBOOK_FILE}::test_notebook_runs[02_worlds]": 40.0,
    f"{NOTEBOOK_FILE}::test_notebook_runs[08_interop]": 30.0,
    f"{NOTEBOOK_FILE}::test_notebook_runs[01_trees]": 20.0,
}
SECONDS_PER_TEST = 1.5


def unit_of(nodeid: str) -> str:
    """The work unit of a test: its file, or the test itself for a notebook."""
    path = nodeid.split("::", 1)[0]
    return nodeid if path == NOTEBOOK_FILE else path


def estimated_seconds(unit: str, n_tests: int) -> float:
    return ESTIMATED_SECONDS.get(unit, SECONDS_PER_TEST * n_tests)


class CostlyFirstScheduling(LoadFileScheduling):
    """LoadFileScheduling that splits the notebooks and assigns the costliest unit first."""

    def _split_scope(self, nodeid: str) -> str:
        return unit_of(nodeid)

    def _assign_work_unit(self, node) -> None:  # noqa: ANN001 - xdist's WorkerController
        costliest = max(self.workqueue, key=lambda u: estimated_seconds(u, len(self.workqueue[u])))
        self.workqueue.move_to_end(costliest, last=False)
        super()._assign_work_unit(node)
