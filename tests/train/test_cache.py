"""The persistent compilation cache the CLI and notebooks turn on (train/io/cache.py)."""

import subprocess
import sys
from pathlib import Path

from train.io.cache import cache_dir


def test_cache_folder_follows_the_environment():
    assert cache_dir({"HOME": "/home/u"}) == Path("/home/u/.cache/jaxbt/jax")
    assert cache_dir({"HOME": "/home/u", "XDG_CACHE_HOME": "/xdg"}) == Path("/xdg/jaxbt/jax")
    assert cache_dir({"HOME": "/home/u", "XDG_CACHE_HOME": "/xdg",
                      "JAX_COMPILATION_CACHE_DIR": "/given"}) == Path("/given")
    assert cache_dir({"HOME": "/home/u", "JAX_COMPILATION_CACHE_DIR": ""}) is None


def _run(code: str, env: dict) -> str:
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, check=True, timeout=120)
    return done.stdout.strip().splitlines()[-1]


PROGRAM = """
import jax, jax.numpy as jnp
from train.io.cache import enable_compilation_cache
print(enable_compilation_cache())
jax.jit(lambda x: jnp.sin(x) * 3.0 + 1.0)(jnp.arange(7.0)).block_until_ready()
"""


def test_enabled_cache_stores_compiled_programs_under_xdg(tmp_path):
    env = {"HOME": str(tmp_path / "home"), "XDG_CACHE_HOME": str(tmp_path / "xdg"),
           "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0", "JAX_PLATFORMS": "cpu",
           "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    folder = tmp_path / "xdg" / "jaxbt" / "jax"
    assert _run(PROGRAM, env) == str(folder)
    assert any(folder.iterdir()), "no compiled program was written to the cache"

