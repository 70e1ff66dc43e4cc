"""Shared test setup: a persistent JAX compilation cache, XLA's backend at optimisation level 1,
the --slow option, the xdist scheduler that balances `--dist loadfile` (tests/_schedule.py), and
with `JAXBT_COMPILE_LOG=FILE` a JSON line per XLA compile (test, program, seconds, cache hit)."""

import json
import os
from pathlib import Path

import pytest

os.environ.setdefault(
    "JAX_COMPILATION_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".cache" / "jax"))

# A cold suite spends most of its time in XLA's backend compiling programs it then runs briefly.
# Level 1 (the default is 2) compiles them faster and runs them about as fast, without fast math;
# it is not bit-identical to level 2 in every program (a whole DQN CartPole run rounds differently),
# so the tests assert behaviour that holds at both levels. Set before JAX starts its backend, so the
# notebooks' kernels and the tests' subprocesses inherit it; a level given in XLA_FLAGS wins.
_xla_flags = os.environ.get("XLA_FLAGS", "")
if "--xla_backend_optimization_level" not in _xla_flags:
    os.environ["XLA_FLAGS"] = f"{_xla_flags} --xla_backend_optimization_level=1".strip()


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


_current_test = {"id": None}


def pytest_configure(config: pytest.Config) -> None:
    path = os.environ.get("JAXBT_COMPILE_LOG")
    if not path:
        return
    from jax import monitoring

    log = open(path, "a", buffering=1)  # noqa: SIM115 (lives as long as the session)
    hit = {"last": False}  # a cache hit is recorded just before its compile's duration

    def on_event(event: str, **kwargs: object) -> None:
        if event == "/jax/compilation_cache/cache_hits":
            hit["last"] = True

    def on_duration(event: str, secs: float, **kwargs: object) -> None:
        if event.startswith("/jax/core/compile/"):
            backend = event.endswith("backend_compile_duration")
            was_hit, hit["last"] = backend and hit["last"], hit["last"] and not backend
            log.write(json.dumps({"test": _current_test["id"], "event": event.rsplit("/", 1)[1],
                                  "fun": kwargs.get("fun_name"), "secs": round(secs, 3),
                                  "hit": was_hit}) + "\n")

    monitoring.register_event_listener(on_event)
    monitoring.register_event_duration_secs_listener(on_duration)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None):  # noqa: ANN201
    _current_test["id"] = item.nodeid
    yield
    _current_test["id"] = None
