"""Flax networks (MLP torso, Q-network with optional dueling, actor-critic) and categorical heads.

Discrete and MultiDiscrete actions share one layout: flat logits (or Q-values) of size
`sum(nvec)`, one slice per sub-action. Masks are flat bool arrays of the same size; a masked
entry's logit becomes `MASKED_LOGIT`, so it gets probability exactly 0 and is never the argmax.
"""

from __future__ import annotations

import contextvars
from collections.abc import Callable, Sequence
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from train.core import ActionSpec

MASKED_LOGIT = -1e9  # finite, so p * log p stays 0 * finite = 0 in the entropy
ACTIVATIONS: dict[str, Callable[[jax.Array], jax.Array]] = {
    "tanh": nn.tanh,
    "relu": nn.relu,
    "gelu": nn.gelu,
}


def _activation(name: str) -> Callable[[jax.Array], jax.Array]:
    if name not in ACTIVATIONS:
        raise ValueError(f"activation: unknown {name!r}; choose one of {sorted(ACTIVATIONS)}")
    return ACTIVATIONS[name]


@jax.custom_batching.custom_vmap
def _qr(a: jax.Array) -> tuple[jax.Array, jax.Array]:
    q, r = jnp.linalg.qr(a)
    return q, r


@_qr.def_vmap
def _qr_one_at_a_time(axis_size: int, in_batched: list, a: jax.Array) -> tuple:
    # jaxlib's batched CPU QR splits the batch over XLA's intra-op pool from a thread of that
    # pool and can deadlock there (seen with seeds vmapped on 2 cores); per matrix it does not.
    if not in_batched[0]:
        return _qr(a), (False, False)
    return jax.lax.map(_qr, a), (True, True)


# While `init_batched` runs a module's init: the random kernels asked for so far, as
# (placeholder, key, shape, kind, scale, dtype); their draws are made afterwards, together.
_DEFERRED: contextvars.ContextVar[list | None] = contextvars.ContextVar("deferred", default=None)
_TRUNCATED_NORMAL_STD = 0.87962566103423978  # std of a standard normal truncated to (-2, 2)


def _deferrable(kind: str, scale: float, direct: nn.initializers.Initializer
                ) -> nn.initializers.Initializer:
    """`direct`, or inside `init_batched` a placeholder whose draw is made later with others."""

    def init(key: jax.Array, shape: Sequence[int], dtype: jnp.dtype = jnp.float32) -> jax.Array:
        pending = _DEFERRED.get()
        if pending is None:
            return direct(key, shape, dtype)
        placeholder = jnp.zeros(tuple(shape), dtype)
        pending.append((placeholder, key, tuple(shape), kind, scale, dtype))
        return placeholder

    return init


def _orthogonal(scale: float) -> nn.initializers.Initializer:
    """`nn.initializers.orthogonal(scale)` for (in, out) kernels, value for value, with the QR
    of a vmapped init (seeds trained at once) taken one matrix at a time (`_qr`)."""

    def direct(key: jax.Array, shape: Sequence[int], dtype: jnp.dtype = jnp.float32
               ) -> jax.Array:
        n = _normal_shape(shape)
        return _orthogonalise(jax.random.normal(key, n, dtype), shape, scale, dtype)

    return _deferrable("orthogonal", scale, direct)


def _lecun_normal() -> nn.initializers.Initializer:
    """flax's default Dense kernel init (`nn.initializers.lecun_normal()`), value for value,
    deferrable by `init_batched` like `_orthogonal`."""
    return _deferrable("lecun_normal", 1.0, nn.linear.default_kernel_init)


def _lecun_scale(z: jax.Array, shape: Sequence[int], dtype: jnp.dtype) -> jax.Array:
    # variance_scaling(1, "fan_in", "truncated_normal") of an (..., in, out) kernel
    fan_in = int(np.prod(shape[:-1]))
    std = jnp.sqrt(jnp.array(1.0 / fan_in, dtype)) / jnp.array(_TRUNCATED_NORMAL_STD, dtype)
    return z.reshape(tuple(shape)) * std


def _normal_shape(shape: Sequence[int]) -> tuple[int, int]:
    n_rows, n_cols = int(np.prod(shape[:-1])), int(shape[-1])
    return max(n_rows, n_cols), min(n_rows, n_cols)


def _orthogonalise(z: jax.Array, shape: Sequence[int], scale: float, dtype: jnp.dtype
                   ) -> jax.Array:
    n_rows, n_cols = int(np.prod(shape[:-1])), int(shape[-1])
    q, r = _qr(z)
    q = q * jnp.expand_dims(jnp.sign(jnp.diagonal(r)), -2)
    q = q.T if n_rows < n_cols else q
    return jnp.array(scale, dtype) * q.reshape(tuple(shape))


# Per kind of deferred kernel: its flat standard draw, and how a cut of it becomes the kernel.
_DRAWS: dict[str, tuple[Callable, Callable]] = {
    "orthogonal": (
        lambda k, n, d: jax.random.normal(k, (n,), d),
        lambda z, shape, scale, d: _orthogonalise(z.reshape(_normal_shape(shape)), shape, scale,
                                                  d),
    ),
    "lecun_normal": (
        lambda k, n, d: jax.random.truncated_normal(k, -2, 2, (n,), d),
        lambda z, shape, scale, d: _lecun_scale(z, shape, d),
    ),
}


def init_batched(module: nn.Module, key: jax.Array, *args: Any) -> Any:
    """`module.init(key, *args)`, value for value, with the random draws of its kernels (the
    normal draws of orthogonal ones, the truncated normal of lecun_normal ones) made in one
    vectorised call per kind and dtype instead of one per layer: XLA compiles one draw
    (threefry and the inverse error function) instead of one per kernel. A draw's value at a
    flat index depends only on its key and that index, so the longest draw cut to each kernel's
    size is that kernel's own draw."""
    pending: list = []
    token = _DEFERRED.set(pending)
    try:
        variables = module.init(key, *args)
    finally:
        _DEFERRED.reset(token)
    # Flax may also call an initialiser inside a trace of its own (a shared submodule) whose
    # result it drops: only kernels that reached the variables are drawn.
    kept = {id(x) for x in jax.tree.leaves(variables)}
    pending = [item for item in pending if id(item[0]) in kept]
    values: dict[int, jax.Array] = {}
    for kind, dtype in dict.fromkeys((item[3], item[5]) for item in pending):
        draw, finish = _DRAWS[kind]
        group = [item for item in pending if item[3] == kind and item[5] == dtype]
        longest = max(int(np.prod(item[2])) for item in group)
        keys = jnp.stack([item[1] for item in group])
        draws = jax.vmap(lambda k, d=dtype, n=longest, f=draw: f(k, n, d))(keys)
        for row, (placeholder, _, shape, _, scale, _) in zip(draws, group, strict=True):
            values[id(placeholder)] = finish(row[: int(np.prod(shape))], shape, scale, dtype)
    return jax.tree.map(lambda x: values.get(id(x), x), variables)


class MLP(nn.Module):
    """Dense layers of the given widths, each followed by the activation."""

    widths: Sequence[int]
    activation: str = "tanh"
    orthogonal_init: bool = True

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        act = _activation(self.activation)
        init = _orthogonal(np.sqrt(2.0)) if self.orthogonal_init else _lecun_normal()
        for width in self.widths:
            x = act(nn.Dense(width, kernel_init=init)(x))
        return x


class QNetwork(nn.Module):
    """Q-values (flat, one slice per sub-action). Dueling: separate value and advantage streams
    (as Stable-Baselines' deepq MLP), Q = V + A - mean(A) within each sub-action."""

    nvec: Sequence[int]
    widths: Sequence[int] = (64, 64)
    activation: str = "relu"
    dueling: bool = False

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        x = obs.astype(jnp.float32)
        n_logits = int(sum(self.nvec))
        adv = nn.Dense(n_logits, kernel_init=_lecun_normal())(
            MLP(self.widths, self.activation, False)(x))
        if not self.dueling:
            return adv
        value = nn.Dense(len(self.nvec), kernel_init=_lecun_normal())(
            MLP(self.widths, self.activation, False)(x))
        parts = []
        for i, (lo, hi) in enumerate(_slices(self.nvec)):
            a = adv[..., lo:hi]
            parts.append(value[..., i : i + 1] + a - a.mean(axis=-1, keepdims=True))
        return jnp.concatenate(parts, axis=-1)


class ActorCritic(nn.Module):
    """Policy logits (flat) and a scalar value. `shared_torso=False` (the default, as
    Stable-Baselines' MlpPolicy) gives actor and critic separate MLPs."""

    nvec: Sequence[int]
    widths: Sequence[int] = (64, 64)
    activation: str = "tanh"
    shared_torso: bool = False

    def setup(self) -> None:
        self.actor_torso = MLP(self.widths, self.activation)
        self.critic_torso = (
            self.actor_torso if self.shared_torso else MLP(self.widths, self.activation)
        )
        self.policy_head = nn.Dense(int(sum(self.nvec)), kernel_init=_orthogonal(0.01))
        self.value_head = nn.Dense(1, kernel_init=_orthogonal(1.0))

    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        x = obs.astype(jnp.float32)
        logits = self.policy_head(self.actor_torso(x))
        value = self.value_head(self.critic_torso(x))[..., 0]
        return logits, value

    def value(self, obs: jax.Array) -> jax.Array:
        return self.value_head(self.critic_torso(obs.astype(jnp.float32)))[..., 0]


def _slices(nvec: Sequence[int]) -> list[tuple[int, int]]:
    bounds = np.concatenate([[0], np.cumsum(nvec)]).astype(int)
    return [(int(bounds[i]), int(bounds[i + 1])) for i in range(len(nvec))]


def apply_mask(logits: jax.Array, mask: jax.Array | None) -> jax.Array:
    """Logits with masked-out entries set to MASKED_LOGIT (mask None: unchanged)."""
    if mask is None:
        return logits
    return jnp.where(mask, logits, MASKED_LOGIT)


def _per_sub(spec: ActionSpec, logits: jax.Array, fn) -> list[jax.Array]:
    return [fn(logits[..., lo:hi]) for lo, hi in _slices(spec.nvec)]


def _stack_action(spec: ActionSpec, parts: list[jax.Array]) -> jax.Array:
    if spec.scalar:
        return parts[0].astype(jnp.int32)
    return jnp.stack(parts, axis=-1).astype(jnp.int32)


def _action_parts(spec: ActionSpec, action: jax.Array) -> list[jax.Array]:
    if spec.scalar:
        return [action]
    return [action[..., i] for i in range(len(spec.nvec))]


def greedy_action(spec: ActionSpec, logits: jax.Array) -> jax.Array:
    """Argmax of each sub-action's slice (scalar for Discrete, (k,) for MultiDiscrete)."""
    return _stack_action(spec, _per_sub(spec, logits, lambda x: jnp.argmax(x, axis=-1)))


def sample_action(key: jax.Array, spec: ActionSpec, logits: jax.Array) -> jax.Array:
    """A categorical sample from each sub-action's slice."""
    keys = jax.random.split(key, len(spec.nvec))
    parts = [
        jax.random.categorical(k, logits[..., lo:hi], axis=-1)
        for k, (lo, hi) in zip(keys, _slices(spec.nvec), strict=True)
    ]
    return _stack_action(spec, parts)


def log_prob(spec: ActionSpec, logits: jax.Array, action: jax.Array) -> jax.Array:
    """Log-probability of `action`, summed over sub-actions."""
    total = 0.0
    for (lo, hi), a in zip(_slices(spec.nvec), _action_parts(spec, action), strict=True):
        logp = jax.nn.log_softmax(logits[..., lo:hi], axis=-1)
        total = total + jnp.take_along_axis(logp, a[..., None].astype(jnp.int32), axis=-1)[..., 0]
    return total


def entropy(spec: ActionSpec, logits: jax.Array) -> jax.Array:
    """Entropy, summed over sub-actions; masked entries (probability 0) contribute 0."""
    total = 0.0
    for lo, hi in _slices(spec.nvec):
        logp = jax.nn.log_softmax(logits[..., lo:hi], axis=-1)
        p = jnp.exp(logp)
        total = total - jnp.sum(jnp.where(p > 0, p * logp, 0.0), axis=-1)
    return total


def select_q(spec: ActionSpec, q: jax.Array, action: jax.Array) -> jax.Array:
    """Q-value of the taken sub-actions: shape (..., n_sub)."""
    parts = [
        jnp.take_along_axis(q[..., lo:hi], a[..., None].astype(jnp.int32), axis=-1)[..., 0]
        for (lo, hi), a in zip(_slices(spec.nvec), _action_parts(spec, action), strict=True)
    ]
    return jnp.stack(parts, axis=-1)


def random_action(
    key: jax.Array, spec: ActionSpec, mask: jax.Array, batch: tuple = ()
) -> jax.Array:
    """Uniform over allowed actions of each sub-action."""
    logits = jnp.where(mask, 0.0, MASKED_LOGIT)
    logits = jnp.broadcast_to(logits, batch + (spec.n_logits,))
    return sample_action(key, spec, logits)


def allow_all_if_empty(mask: jax.Array, nvec: tuple[int, ...]) -> jax.Array:
    """Per sub-action, a mask with nothing allowed becomes all allowed (a next state in which
    the node could not act gives no information about its choices; this keeps targets finite)."""
    offsets = np.cumsum((0,) + tuple(nvec))
    parts = []
    for g in range(len(nvec)):
        m = mask[..., offsets[g]:offsets[g + 1]]
        parts.append(jnp.where(m.any(axis=-1, keepdims=True), m, True))
    return jnp.concatenate(parts, axis=-1)
