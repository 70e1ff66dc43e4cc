"""Which part of a tree run became non-finite first, computed inside the jitted update.

Each update reports one int, `guard`: -1 while everything checked is sound, else the index of
the first bad item in `guard_names(...)`'s order: world fields (at the chunk's end; NaN only,
since a world uses inf as a sentinel, e.g. a ray that hit nothing), then observation keys (NaN,
at every tick, before finished worlds are reset), then each learning node's rewards and
observations (NaN or inf; named by the node; only where it was ticked). The host loop
(`train.io.run`) turns it into an error that names the item and the update.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp


def _path(path: tuple) -> str:
    return "/".join(str(getattr(p, "key", getattr(p, "idx", getattr(p, "name", p))))
                    for p in path)


def _checks(world: Any, obs_finite: Mapping[str, Any], emitted: Mapping[str, Any]
            ) -> list[tuple[str, jax.Array]]:
    out = []
    for path, leaf in jax.tree_util.tree_flatten_with_path(world)[0]:
        if jnp.issubdtype(leaf.dtype, jnp.inexact):  # inf is a world's sentinel (nothing hit)
            out.append((f"world/{_path(path)}", ~jnp.isnan(leaf).any()))
    for name in sorted(obs_finite):
        out.append((f"observation/{name}", jnp.asarray(obs_finite[name]).all()))
    for node, steps in emitted.items():
        valid = steps.valid
        reward = steps.transition.reward
        out.append((f"{node}/reward", (jnp.isfinite(reward) | ~valid).all()))
        ok_obs = jnp.isfinite(steps.transition.obs).all(axis=-1)
        out.append((f"{node}/observation", (ok_obs | ~valid).all()))
    return out


def guard_code(world: Any, obs_finite: Mapping[str, Any], emitted: Mapping[str, Any]
               ) -> jax.Array:
    """-1 if every checked item is finite, else the index of the first that is not (int32).
    `world` is the state at the chunk's end, `obs_finite` the rollout's per-step flags."""
    flags = jnp.stack([ok for _, ok in _checks(world, obs_finite, emitted)])
    return jnp.where(flags.all(), -1, jnp.argmin(flags)).astype(jnp.int32)


def guard_names(world: Any, obs_finite: Mapping[str, Any], emitted: Mapping[str, Any]
                ) -> list[str]:
    """The names `guard_code` indexes (from shapes alone: pass abstract values)."""
    names: list[str] = []

    def record(w, o, e):
        names.extend(n for n, _ in _checks(w, o, e))
        return 0

    jax.eval_shape(record, world, obs_finite, emitted)
    return names


__all__ = ["guard_code", "guard_names"]
