"""The blackboard: declared, typed entries that live in the tree state.

Each entry has a value, a `known` flag and an age in ticks since it was last set. An entry
declared with `forget_after=k` is forgotten k ticks after it was set: set during tick t, it is
known during ticks t .. t+k-1 and unknown from tick t+k.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import jax.numpy as jnp
import numpy as np

from jaxbt.errors import BlackboardValueError, UnknownEntryError

KNOWN_SUFFIX = ".known"
AGE_LIMIT = 2**30  # ages saturate here so a long run cannot overflow int32


@dataclasses.dataclass(frozen=True)
class Entry:
    """A declared blackboard entry: its name, shape, dtype, initial value and forgetting delay."""

    name: str
    shape: tuple[int, ...] = ()
    dtype: Any = jnp.float32
    default: Any = 0
    forget_after: int | None = None

    def __post_init__(self) -> None:
        where = f"Entry({self.name!r})"
        if not isinstance(self.name, str) or not self.name or self.name.endswith(KNOWN_SUFFIX):
            raise BlackboardValueError(
                where, f"name must be a non-empty str not ending in {KNOWN_SUFFIX!r}")
        object.__setattr__(self, "shape", tuple(int(d) for d in self.shape))
        object.__setattr__(self, "dtype", np.dtype(self.dtype))
        fa = self.forget_after
        if fa is not None and (isinstance(fa, bool) or not isinstance(fa, int) or fa < 1):
            raise BlackboardValueError(
                where, f"forget_after must be None or an int >= 1, got {fa!r}")
        try:
            np.broadcast_to(np.asarray(self.default, dtype=self.dtype), self.shape)
        except (ValueError, TypeError) as err:
            raise BlackboardValueError(
                where, f"default {self.default!r} does not fit shape {self.shape}") from err

    def initial(self) -> jnp.ndarray:
        """The entry's value before anything sets it."""
        return jnp.broadcast_to(jnp.asarray(self.default, dtype=self.dtype), self.shape)


def check_entries(entries: Sequence[Entry]) -> tuple[Entry, ...]:
    """Validate a declaration list: Entry objects with distinct names."""
    out = tuple(entries)
    seen: set[str] = set()
    for i, e in enumerate(out):
        if not isinstance(e, Entry):
            raise BlackboardValueError(
                f"blackboard[{i}]", f"expected an Entry, got {type(e).__name__}")
        if e.name in seen:
            raise BlackboardValueError(f"blackboard[{i}]", f"entry {e.name!r} declared twice")
        seen.add(e.name)
    return out


class BlackboardView(Mapping):
    """What conditions and actions see as `bb`: `bb["x"]` is the current value of entry x,
    `bb["x.known"]` (or `bb.known("x")`) whether it holds one. Unknown names are refused."""

    def __init__(self, values: Mapping[str, Any], known: Mapping[str, Any], path: str) -> None:
        self._values = values
        self._known = known
        self._path = path

    def __getitem__(self, key: str) -> Any:
        if isinstance(key, str) and key.endswith(KNOWN_SUFFIX):
            name = key[: -len(KNOWN_SUFFIX)]
            if name in self._known:
                return self._known[name]
        elif key in self._values:
            return self._values[key]
        raise UnknownEntryError(
            self._path, f"reads blackboard entry {key!r}, which is not declared "
            f"(declared: {sorted(self._values)})")

    def known(self, name: str) -> Any:
        """Whether entry `name` currently holds a value."""
        return self[name + KNOWN_SUFFIX]

    def __iter__(self) -> Iterator[str]:
        for name in self._values:
            yield name
            yield name + KNOWN_SUFFIX

    def __len__(self) -> int:
        return 2 * len(self._values)
