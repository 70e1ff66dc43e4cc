"""The reference interpreter on its own, against outcomes worked out by hand for Figure 13."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

import jaxbt as bt

KEEP = -2
COMMAND = dict(forward=jnp.int32(KEEP), strafe=jnp.int32(KEEP), attack=jnp.int32(KEEP),
               look_at_enemy=jnp.bool_(False))
OBS = dict(enemy_close=jnp.bool_(True), enemy_distance=jnp.float32(3.0),
           enemy_targeted=jnp.bool_(False))


def cond(name, fn):
    return bt.Condition(name, lambda o, b: fn(o))


def action(name, status, **cmd):
    return bt.Action(name, lambda o, b: bt.act(status, **cmd))


FIGURE_13 = bt.Sequence([
    cond("enemy close?", lambda o: o["enemy_close"]),
    bt.Fallback([cond("enemy in range?", lambda o: o["enemy_distance"] < 3.5),
                 action("move forward", bt.RUNNING, forward=1)]),
    bt.Fallback([cond("safe distance?", lambda o: o["enemy_distance"] > 2.5),
                 action("move backward", bt.RUNNING, forward=-1)]),
    action("stop move", bt.SUCCESS, forward=0),
    bt.Fallback([cond("enemy targeted?", lambda o: o["enemy_targeted"]),
                 action("target enemy", bt.SUCCESS, look_at_enemy=True)]),
    action("move left", bt.SUCCESS, strafe=-1),
    action("start attack", bt.SUCCESS, attack=1),
])


@pytest.fixture(scope="module")
def ref() -> bt.ReferenceTree:
    return bt.reference(bt.compile(FIGURE_13, obs=OBS, command=COMMAND))


@pytest.mark.parametrize("close, distance, targeted, status, command, last_ticked", [
    (False, 3.0, False, bt.FAILURE, (KEEP, KEEP, KEEP, False), "root/0:enemy close?"),
    (True, 9.0, False, bt.RUNNING, (1, KEEP, KEEP, False), "root/1:Fallback/1:move forward"),
    (True, 2.0, True, bt.RUNNING, (-1, KEEP, KEEP, False), "root/2:Fallback/1:move backward"),
    (True, 3.0, False, bt.SUCCESS, (0, -1, 1, True), "root/6:start attack"),
    (True, 3.0, True, bt.SUCCESS, (0, -1, 1, False), "root/6:start attack"),
])
def test_figure_13_by_hand(ref, close, distance, targeted, status, command, last_ticked) -> None:
    obs = dict(enemy_close=np.bool_(close), enemy_distance=np.float32(distance),
               enemy_targeted=np.bool_(targeted))
    out = ref.tick(None, ref.tree.init(), obs)
    assert int(out.status) == status
    got = tuple(out.command[k].item() for k in ("forward", "strafe", "attack", "look_at_enemy"))
    assert got == command
    ticked = [info.path for info in ref.tree.nodes if out.trace.ticked[info.index]]
    assert ticked[-1] == last_ticked
    assert int(out.trace.status[0]) == status
    assert all(out.trace.status[i] == bt.INVALID
               for i in range(len(ref.tree.nodes)) if not out.trace.ticked[i])
