"""Checked commands: what `sims.step(..., checked=True)` does to a command before the tick.

Callers that pass commands from outside the project's own trees (gymnasium/brax adapters,
training on user actions, hand-written commands) use the checked mode; the fast path trusts
its command. The checks:

- field names (trace-time, free under jit): a missing or unknown field raises `CommandError`
  naming it;
- shape: every field must be a scalar per world (after vmap), else `CommandError`;
- values (a few elementwise ops): each field is cast to its dtype; a NaN in a float field
  means "no change" (the field's no-op value, 0 for `turn`/`pitch`); +-inf and other
  out-of-range floats are clipped to the field's range (`FLOAT_RANGES`). Integer fields are
  already safe in `step` (settings are clipped, out-of-range item and recipe ids are ignored).
"""

from __future__ import annotations

import jax.numpy as jnp

from sims import commands

FLOAT_RANGES: dict[str, tuple[float, float]] = {
    "turn": (-180.0, 180.0),  # degrees; step clips again to params.turn_limit
    "pitch": (-180.0, 180.0),
}
"""Float command field -> (low, high) its checked value is clipped to."""


class CommandError(TypeError):
    """A command dict that `step` cannot read (names the field)."""


def check_command(command: commands.Command) -> commands.Command:
    """The command with its fields checked by name and shape, cast to their dtypes, and its
    non-finite floats neutralised (see the module docstring); raises CommandError."""
    if not isinstance(command, dict):
        raise CommandError(f"command must be a dict of arrays, got {type(command).__name__}")
    missing = [k for k in commands.FIELDS if k not in command]
    unknown = sorted(str(k) for k in command if k not in commands.FIELDS)
    if missing or unknown:
        raise CommandError(
            f"command fields do not match: missing {missing}, unknown {unknown} "
            f"(fields are {commands.FIELDS})"
        )
    noop = commands.noop()
    out = {}
    for name in commands.FIELDS:
        value = jnp.asarray(command[name])
        if value.shape != ():
            raise CommandError(
                f"command field {name!r} must be a scalar per world, got shape {value.shape}"
            )
        default = noop[name]
        if jnp.issubdtype(value.dtype, jnp.floating) and not jnp.issubdtype(
            default.dtype, jnp.floating
        ):
            # a float for an int/bool field: NaN means no change, the rest rounds toward zero
            value = jnp.where(jnp.isfinite(value), value, default.astype(value.dtype))
        value = value.astype(default.dtype)
        if jnp.issubdtype(default.dtype, jnp.floating):
            lo, hi = FLOAT_RANGES.get(name, (-jnp.inf, jnp.inf))
            value = jnp.where(jnp.isnan(value), default, jnp.clip(value, lo, hi))
            if name not in FLOAT_RANGES:
                value = jnp.where(jnp.isfinite(value), value, default)
        out[name] = value
    return out
