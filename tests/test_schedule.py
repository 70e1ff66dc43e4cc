"""The xdist scheduler's cost table names units that exist, and every notebook has a cost."""

from pathlib import Path

from _schedule import ESTIMATED_SECONDS, NOTEBOOK_FILE, estimated_seconds, unit_of

ROOT = Path(__file__).resolve().parents[1]


def test_every_estimated_unit_exists_and_every_notebook_is_estimated():
    for unit in ESTIMATED_SECONDS:
        path, _, test = unit.partition("::")
        assert (ROOT / path).is_file(), unit
        if test:
            stem = test.split("[", 1)[1].rstrip("]")
            assert (ROOT / "notebooks" / f"{stem}.ipynb").is_file(), unit
    for notebook in (ROOT / "notebooks").glob("[0-9]*.ipynb"):
        assert f"{NOTEBOOK_FILE}::test_notebook_runs[{notebook.stem}]" in ESTIMATED_SECONDS


def test_notebooks_are_units_of_their_own_and_files_keep_their_tests_together():
    nb = f"{NOTEBOOK_FILE}::test_notebook_runs[06_house]"
    assert unit_of(nb) == nb
    assert unit_of("tests/train/test_exp4.py::test_x[1]") == "tests/train/test_exp4.py"
    assert estimated_seconds(nb, 1) > estimated_seconds("tests/unlisted.py", 10)
