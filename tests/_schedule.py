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

# Seconds per unit on a cold compilation cache (session 22's `--durations=0` run, XLA level 1,
# this 2-core machine); units not listed are estimated by their test count. Only the order matters.
ESTIMATED_SECONDS = {
    f"{NOTEBOOK_FILE}::test_notebook_runs[06_house]": 235.0,
    f"{NOTEBOOK_FILE}::test_notebook_runs[05_type_specific]": 180.0,
    "tests/train/test_cartpole.py": 120.0,
    f"{NOTEBOOK_FILE}::test_notebook_runs[07_nested]": 115.0,
    "tests/train/test_exp4.py": 115.0,
    "tests/train/test_probes.py": 100.0,
    "tests/train/test_redesign_behaviour.py": 100.0,
    "tests/sims/test_house.py": 95.0,
    f"{NOTEBOOK_FILE}::test_notebook_runs[03_execution_node]": 95.0,
    "tests/train/test_tree_learning.py": 90.0,
    f"{NOTEBOOK_FILE}::test_notebook_runs[04_control_flow_node]": 80.0,
    "tests/sims/test_invariants.py": 70.0,
    "tests/sims/test_adapters.py": 70.0,
    "tests/train/test_validation.py": 65.0,
    "tests/train/test_seeds.py": 60.0,
    "tests/train/test_experiments.py": 55.0,
    "tests/train/test_networks.py": 55.0,
    "tests/train/test_devices.py": 50.0,
    "tests/train/test_nested_nodes.py": 40.0,
    "tests/train/test_option_credit.py": 40.0,
    "tests/sims/test_scenarios.py": 40.0,
    f"{NOTEBOOK_FILE}::test_notebook_runs[02_worlds]": 40.0,
    "tests/sims/test_arrow_pool.py": 35.0,
    "tests/jaxbt/test_compile_table.py": 35.0,
    "tests/train/test_run.py": 35.0,
    "tests/train/test_two_nodes.py": 35.0,
    "tests/train/test_init_batched.py": 35.0,
    "tests/train/test_losses.py": 30.0,
    "tests/train/test_policies.py": 30.0,
    "tests/train/test_train_bad_input.py": 30.0,
    "tests/train/test_envs.py": 30.0,
    f"{NOTEBOOK_FILE}::test_notebook_runs[01_trees]": 15.0,
    f"{NOTEBOOK_FILE}::test_notebook_runs[08_interop]": 5.0,
}
SECONDS_PER_TEST = 2.0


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
