# The README's two commands: `make demo` and `make test`. Each builds .venv when missing.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export JAX_COMPILATION_CACHE_DIR ?= $(CURDIR)/.cache/jax
export JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS ?= 0.5

.PHONY: demo test bench bench-quick lint venv notebooks

# constraints.txt: the exact versions the tests ran with (`.venv/bin/pip freeze` without the
# editable jaxbt line); pyproject.toml keeps compatible ranges.
$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -c constraints.txt -e ".[dev]"
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/jaxbt demo

test: $(STAMP)
	$(BIN)/python -m pytest -n 2 --dist loadfile tests

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/pip install -q -c constraints.txt -e ".[dev,bench]"
	for b in benchmarks/*.py; do $(BIN)/python $$b || exit 1; done

bench-quick: $(STAMP)
	$(BIN)/pip install -q -c constraints.txt -e ".[dev,bench]"
	for b in benchmarks/*.py; do $(BIN)/python $$b --quick || exit 1; done

# Every numbered notebook executed in place, outputs kept, for a reader to see without running
# anything. Out of the tests' tiny mode (tests/test_notebooks.py sets JAXBT_NOTEBOOK_QUICK=1)
# each trains at most one seed of the quick budget and shows the committed runs of results/.
# One at a time: `make notebooks NOTEBOOKS=notebooks/03_execution_node.ipynb`.
NOTEBOOKS ?= $(sort $(wildcard notebooks/[0-9]*.ipynb))
notebooks: $(STAMP)
	for nb in $(NOTEBOOKS); do \
		(cd $$(dirname $$nb) && JAXBT_NOTEBOOK_QUICK= $(CURDIR)/$(BIN)/jupyter-execute --inplace \
			--timeout=3600 $$(basename $$nb)) || exit 1; \
	done
