"""Shared test setup: a persistent JAX compilation cache, the --slow option, and the xdist
scheduler that balances `--dist loadfile` (tests/_schedule.py)."""

import os
from pathlib import Path

import pytest

os.environ.setdefault(
    "JAX_COMPILATION_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".cache" / "jax"))


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--slow", action="store_true", default=False, help="also run slow tests")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--slow"):
        return
    skip = pytest.mark.skip(reason="slow: run with --slow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config: pytest.Config, log):  # noqa: ANN001, ANN201
    """Under `--dist loadfile`: costliest units first, one unit per notebook."""
    if config.getoption("dist") != "loadfile":
        return None
    from _schedule import CostlyFirstScheduling

    return CostlyFirstScheduling(config, log)
