"""The persistent XLA compilation cache that the `jaxbt` command and the notebooks turn on, so
that a second run loads its compiled programs instead of compiling them again.

The folder is `JAX_COMPILATION_CACHE_DIR` when that is set (an empty value turns the cache off),
else `$XDG_CACHE_HOME/jaxbt/jax`, else `~/.cache/jaxbt/jax`.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

MIN_COMPILE_SECONDS = 0.5  # programs compiling faster than this are not worth a file
"""Unless JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS says otherwise."""


def cache_dir(environ: Mapping[str, str] | None = None) -> Path | None:
    """Where the cache lives for these environment variables (None: turned off)."""
    env = os.environ if environ is None else environ
    if "JAX_COMPILATION_CACHE_DIR" in env:
        given = env["JAX_COMPILATION_CACHE_DIR"]
        return Path(given).expanduser() if given else None
    base = env.get("XDG_CACHE_HOME") or str(Path(env.get("HOME", "~")) / ".cache")
    return Path(base).expanduser() / "jaxbt" / "jax"


def enable_compilation_cache(path: str | Path | None = None) -> Path | None:
    """Point JAX's persistent compilation cache at `path` (default `cache_dir()`) and return
    the folder, or None when the environment turned the cache off. A folder JAX was already
    given (its own config) is kept."""
    import jax

    configured = jax.config.jax_compilation_cache_dir
    if path is None and configured:
        return Path(configured)
    folder = Path(path).expanduser() if path is not None else cache_dir()
    if folder is None:
        return None
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OSError(err.errno, f"compilation cache folder {folder}: {err.strerror}") from None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    if "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in os.environ:
        jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_SECONDS)
    return folder


__all__ = ["MIN_COMPILE_SECONDS", "cache_dir", "enable_compilation_cache"]
