"""One global batch, three layouts, the same learning: a tree-training row and PPO and DQN on
gymnax CartPole (those two with --slow) give the same parameters on 1 device, on 2 forced CPU
devices in one process, and on 2 processes of 1 device each (jax.distributed over gloo on
127.0.0.1, with a checkpoint and a resume in the middle); a process that dies makes the other
stop with a clear error.

Every run is a fresh interpreter (`_distributed_case.py`): the device count and the
distributed runtime are fixed before JAX starts. Each is killed at a hard timeout."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

CASE = Path(__file__).with_name("_distributed_case.py")
FAST, SLOW = ("tree",), ("ppo", "dqn")
NAMES = [*FAST, *(pytest.param(n, marks=pytest.mark.slow) for n in SLOW)]
"""The tree row always; PPO and DQN on CartPole (the same mechanism, two more compiles of
every layout) with --slow."""
TIMEOUT_S = 600


FAST_COMPILE = ("--xla_backend_optimization_level=0", "--xla_llvm_disable_expensive_passes=true")
"""Compiling dominates these runs; every layout is compiled the same way, so the comparison
holds."""


def _env(devices: int = 1, names: tuple[str, ...] = FAST) -> dict[str, str]:
    env = dict(os.environ, JAX_PLATFORMS="cpu", JAXBT_DEVICE_CASES=",".join(names))
    flags = [f for f in env.get("XLA_FLAGS", "").split()
             if not f.startswith("--xla_force_host_platform_device_count")]
    env["XLA_FLAGS"] = " ".join([*flags, *FAST_COMPILE,
                                 f"--xla_force_host_platform_device_count={devices}"])
    return env


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _launch(out: Path, mode: str, *args: str, devices: int = 1,
            names: tuple[str, ...] = FAST) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(CASE), str(out), mode, *args],
                            env=_env(devices, names), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _finish(procs: list[subprocess.Popen], timeout: float) -> list[tuple[int, str]]:
    """Wait for every process (killing all at the timeout); (returncode, stderr) each."""
    out = []
    try:
        for p in procs:
            _, err = p.communicate(timeout=timeout)
            out.append((p.returncode, err))
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.communicate()
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory, request):
    """The 1-device and 2-device runs (one process) and the 2-process run, side by side; the
    2-process run ends with process 1 leaving (exit 3) and process 0 failing its next run."""
    tmp = tmp_path_factory.mktemp("devices")
    port = str(_free_port())
    names = FAST + (SLOW if request.config.getoption("--slow") else ())
    procs = [_launch(tmp / "devices.npz", "devices", devices=2, names=names)]
    procs += [_launch(tmp / "processes.npz", "processes", "2", str(i), f"127.0.0.1:{port}",
                      str(tmp / "checkpoints"), names=names) for i in range(2)]
    (rc, err), (rc0, err0), (rc1, err1) = _finish(procs, TIMEOUT_S)
    assert rc == 0, err[-3000:]
    assert rc1 == 3, err1[-3000:]
    assert (tmp / "processes.npz").exists(), err0[-3000:]
    return {**np.load(tmp / "devices.npz"), **np.load(tmp / "processes.npz"),
            "lost": (rc0, err0)}


def _params(runs, layout: str, name: str) -> dict[str, np.ndarray]:
    prefix = f"{layout}/{name}/"
    return {k[len(prefix):]: v for k, v in runs.items() if k.startswith(prefix)}


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("layout", ["2dev", "2proc"])
def test_same_parameters_on_every_layout(runs, layout, name):
    ref, got = _params(runs, "ref", name), _params(runs, layout, name)
    init = _params(runs, "init", name)
    assert ref and set(got) == set(ref)
    assert int(got.pop("env_steps")) == int(ref.pop("env_steps")) > 0
    init.pop("env_steps")
    scale = max(float(np.abs(v).max()) for v in ref.values())
    moved = max(float(np.abs(ref[k] - init[k]).max()) for k in ref)
    assert moved > 1e-3 * scale  # training changed the parameters, so equality says something
    for k, v in ref.items():
        np.testing.assert_allclose(got[k], v, rtol=1e-4, atol=1e-5 * scale, err_msg=k)


@pytest.mark.parametrize("name", NAMES)
def test_worlds_are_split_over_the_two_devices(runs, name):
    n_devices, shard_rows = runs[f"split/{name}"]
    assert (n_devices, shard_rows) == (2, 2)  # 4 worlds: 2 on each device


def test_the_two_process_run_resumed_from_its_checkpoint(runs):
    for name in FAST:  # half the run, a checkpoint, then the rest from it
        assert int(runs[f"resumed/{name}"]) > 0


def test_a_dead_process_stops_the_other_with_a_clear_error(runs):
    rc, err = runs["lost"]  # within the fixture's hard timeout, not a hang
    assert rc != 0
    assert "ProcessLostError" in err and "another process has probably stopped" in err
