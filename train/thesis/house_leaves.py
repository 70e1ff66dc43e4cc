"""The conditions, actions and blackboard of Experiment 4's house-building trees (Section 7;
trees.md, Figures 37-42) over `sims.house.observe`'s observation and `sims.commands`' fields.

The figures' moves and aims are *markers*: `move to X` writes the point X to the `goal` entry
(known for the one tick it was set in) and returns RUNNING; `aim at the face` sets `aim`. The
motor layer beside the plan (`exp4.motor`) acts on them: the manual moves and aim of Figure
40 in the Manual tree, one `*Movement` and one `*Targeting` node in the learned one, so both
trees share the plan and each learning node appears (and learns) once.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxbt import RUNNING, SUCCESS, Action, Condition, Entry, Forget, IsKnown, Remember, act
from sims import constants
from sims.constants import Block, Item, Recipe
from sims.crafting import can_craft
from sims.grid import is_solid
from sims.house import towards

LOG_PLANKS = 4  # planks one log crafts into (constants.Recipe.PLANKS)
DOOR_PLANKS = 6  # planks the door recipe takes (constants.Recipe.DOOR)
FORGET_LOG = 200
"""Ticks after Find that the known log is forgotten (trees.md: "forgotten after a fixed number
of ticks")."""

CLOSE = 2.0
"""`close to p?`: within this many blocks (horizontal, feet) the manual tree moves slowly."""

TARGETING_RANGE = constants.REACH - 0.5
"""The learned Place: Targeting's face must stay within this distance of the eye."""

HANDOVER = constants.AT_TARGET
"""The learned Place: Movement brings the feet this close (horizontally) to the stand point
(`obs["target_stand"]`, where the support face is in plain view) before Targeting starts."""

STRAY = 1.5
"""Targeting keeps the place while its feet stay this close to the stand point (and the face
in range); beyond, Movement takes over and Targeting's episode ends with Table 7's -3000. The
gap to `HANDOVER` is its slack, so a slow step does not end its episode."""

LOOKING_DOWN = 89.0
"""`look down` succeeds once the pitch is this far down (it turns at most TURN_LIMIT a tick)."""

GOAL, AIM, AIMING, LOG = "goal", "aim", "aiming", "log"


def blackboard() -> tuple[Entry, ...]:
    """The entries: `goal` (x, y, z, slow) and `aim` (1.0) live one tick; `aiming` (set with
    `aim`) is still known the tick after, for `at stand?`'s hysteresis; `log` is Find's
    cell, forgotten after `FORGET_LOG` ticks."""
    return (Entry(GOAL, (4,), jnp.float32, 0.0, forget_after=1),
            Entry(AIM, (), jnp.float32, 0.0, forget_after=1),
            Entry(AIMING, (), jnp.float32, 0.0, forget_after=2),
            Entry(LOG, (3,), jnp.int32, -1, forget_after=FORGET_LOG))


# ---------------------------------------------------------------- what the house needs


def planks_needed(obs) -> jax.Array:
    """Planks the rest of the house takes: one per unplaced block, plus the door's recipe
    while no door is held (the door's own entry counts one plank too many: a margin)."""
    no_door = obs["inventory"][Item.DOOR] < 1
    return obs["blocks_left"] + jnp.where(no_door, DOOR_PLANKS, 0)


def planks_held(obs) -> jax.Array:
    """Planks held, counting each log as the planks it crafts into."""
    inv = obs["inventory"]
    return inv[Item.PLANKS] + LOG_PLANKS * inv[Item.LOG]


def _enough(obs) -> jax.Array:
    return planks_held(obs) >= planks_needed(obs)


def _recipe(obs) -> jax.Array:
    return jnp.where(obs["target_block"] == Block.DOOR, Recipe.DOOR, Recipe.PLANKS)


def cell_centre(cell: jax.Array) -> jax.Array:
    return jnp.asarray(cell, jnp.float32) + 0.5


def body_overlaps_target(obs) -> jax.Array:
    """The agent's box overlaps the target cell (a solid block cannot be placed there)."""
    p, c = obs["agent_position"], obs["target_cell"].astype(jnp.float32)
    w = constants.AGENT_HALF_WIDTH
    lo = jnp.stack([p[0] - w, p[1], p[2] - w])
    hi = jnp.stack([p[0] + w, p[1] + constants.AGENT_HEIGHT, p[2] + w])
    eps = 1e-4
    return jnp.all((lo < c + 1.0 - eps) & (c < hi - eps))


def placeable_aimed(obs) -> jax.Array:
    """Placing now fills the target cell: aimed at its face and the body is out of the way
    (a door may overlap bodies)."""
    door = obs["target_block"] == Block.DOOR
    return obs["target_aimed"] & (door | ~body_overlaps_target(obs))


def log_drop_reachable(obs) -> jax.Array:
    """A log drop lies near, no higher than the pick-up box reaches from the feet."""
    rise = obs["drop_position"][Item.LOG][1] - obs["agent_position"][1]
    top = constants.AGENT_HEIGHT + constants.PICKUP_REACH_Y
    return obs["drop_near"][Item.LOG] & (rise < top)


def movement_goal(obs) -> jax.Array:
    """The point Movement heads for, from the observation alone (for its reward): the log drop
    lying near, else the nearest log, while logs are short; else the next block's stand
    point (`move to stand`)."""
    short = ~_enough(obs) | ((obs["inventory"][obs["target_block"]] < 1)
                             & ~can_craft(obs["inventory"], _recipe(obs)))
    return jnp.where(short, gather_goal(obs), obs["target_stand"])


def gather_goal(obs) -> jax.Array:
    """Where Gather heads: the log drop lying near, else the nearest log."""
    log = cell_centre(obs["nearest_log_cell"])
    return jnp.where(log_drop_reachable(obs), obs["drop_position"][Item.LOG], log)


def goal_distance(obs, point: jax.Array) -> jax.Array:
    """Feet-to-point distance, blocks (Movement's distance)."""
    return jnp.linalg.norm(jnp.asarray(point, jnp.float32)[:3] - obs["agent_position"])


# ---------------------------------------------------------------- conditions


def stand_distance(obs) -> jax.Array:
    """Feet to the stand point, horizontally."""
    d = obs["agent_position"] - obs["target_stand"]
    return jnp.sqrt(d[0] * d[0] + d[2] * d[2])


def targeting_keeps(obs) -> jax.Array:
    """Targeting's place still holds: near the stand point and the face in range."""
    return (stand_distance(obs) <= STRAY) & (obs["face_distance"] <= TARGETING_RANGE)


def at_stand(obs, bb) -> jax.Array:
    """The learned Place's hand-over (hysteresis): within `HANDOVER` of the stand point to
    start aiming; `targeting_keeps` to go on once Targeting aimed last tick."""
    start = (stand_distance(obs) <= HANDOVER) & (obs["face_distance"] <= TARGETING_RANGE)
    return jnp.where(bb.known(AIMING), targeting_keeps(obs), start)


def house_conditions() -> dict[str, Condition]:
    """Figures 37-40's conditions by name."""
    def c(name, fn):
        return Condition(name, lambda obs, bb: fn(obs))

    return {
        "enough logs?": c("enough logs?", _enough),
        "door crafted?": c("door crafted?", lambda o: o["inventory"][Item.DOOR] >= 1),
        "block at p is b?": c("block at p is b?", lambda o: ~o["target_exists"]),
        "has b?": c("has b?", lambda o: o["inventory"][o["target_block"]] >= 1),
        "has source of b?": c("has source of b?",
                              lambda o: can_craft(o["inventory"], _recipe(o))),
        "has 6 planks?": c("has 6 planks?",
                           lambda o: o["inventory"][Item.PLANKS] >= DOOR_PLANKS),
        "log lying near?": c("log lying near?", log_drop_reachable),
        "log within 3.5?": c("log within 3.5?", lambda o: o["nearest_log_in_reach"]),
        "log seen?": c("log seen?", lambda o: o["nearest_log_found"]),
        "b selected?": c("b selected?", lambda o: o["selected"] == o["target_block"]),
        "at p?": c("at p?", lambda o: o["target_xz_distance"] <= constants.AT_TARGET),
        "close to p?": c("close to p?", lambda o: o["target_xz_distance"] <= CLOSE),
        "at stand?": Condition("at stand?", at_stand),
        "target aimed?": c("target aimed?", placeable_aimed),
    }


# ---------------------------------------------------------------- plan actions


def _go(name: str, point_fn, slow: bool = False) -> Action:
    """A move marker: writes `goal` = (point, slow) and returns RUNNING."""
    def fn(obs, bb):
        p = jnp.asarray(point_fn(obs, bb), jnp.float32)
        return act(RUNNING, bb={GOAL: jnp.concatenate([p, jnp.asarray([float(slow)])])})
    return Action(name, fn)


def house_actions() -> dict[str, Action | Remember | IsKnown | Forget]:
    """Figures 37-40's actions by name (moves and aims are markers, see the module)."""
    target = lambda obs, bb: cell_centre(obs["target_cell"])  # noqa: E731
    return {
        "craft planks": Action("craft planks",
                               lambda obs, bb: act(RUNNING, craft=int(Recipe.PLANKS))),
        "craft door": Action("craft door", lambda obs, bb: act(RUNNING, craft=int(Recipe.DOOR))),
        "craft b": Action("craft b", lambda obs, bb: act(RUNNING, craft=_recipe(obs))),
        "move to item": _go("move to item", lambda obs, bb: obs["drop_position"][Item.LOG]),
        "select tool": Action("select tool", lambda obs, bb: act(SUCCESS, select=int(Item.HAND))),
        "mine block": Action("mine block", lambda obs, bb: act(
            RUNNING, attack=1, forward=0, strafe=0,
            turn=jnp.clip(obs["nearest_log_yaw"], -constants.TURN_LIMIT, constants.TURN_LIMIT),
            pitch=jnp.clip(obs["nearest_log_pitch"], -constants.TURN_LIMIT,
                           constants.TURN_LIMIT))),
        "know log?": IsKnown(LOG, name="know where log is?"),
        "move to known log": _go("move to known log", lambda obs, bb: cell_centre(bb[LOG])),
        "find log": Remember(LOG, lambda obs, bb: obs["nearest_log_cell"], name="find log"),
        "forget log": Forget(LOG, name="forget log"),
        "select b": Action("select b", lambda obs, bb: act(SUCCESS, select=obs["target_block"])),
        "move slowly to p": _go("move slowly to p", target, slow=True),
        "move to p": _go("move to p", target),
        "move to stand": _go("move to stand", lambda obs, bb: obs["target_stand"]),
        "jump": Action("jump", lambda obs, bb: act(SUCCESS, jump=True, forward=0, strafe=0)),
        "look down": Action("look down", lambda obs, bb: act(
            jnp.where(obs["agent_pitch"] >= LOOKING_DOWN, SUCCESS, RUNNING),
            pitch=jnp.clip(90.0 - obs["agent_pitch"], 0.0, constants.TURN_LIMIT))),
        "aim at face": Action("aim at face",
                              lambda obs, bb: act(RUNNING, bb={AIM: 1.0, AIMING: 1.0})),
        "place": Action("place", lambda obs, bb: act(RUNNING, place=True, forward=0, strafe=0,
                                                     attack=0)),
        "stop attack": Action("stop attack", lambda obs, bb: act(SUCCESS, attack=0)),
    }


# ---------------------------------------------------------------- the manual motor layer


def _ahead(obs) -> jax.Array:
    """The (x, z) offset, each -1..1, of the cell just ahead of the agent's feet."""
    yaw = jnp.deg2rad(obs["agent_yaw"])
    p = obs["agent_position"]
    probe = p[jnp.asarray([0, 2])] + 0.6 * jnp.stack([-jnp.sin(yaw), jnp.cos(yaw)])
    return jnp.clip(jnp.floor(probe) - jnp.floor(p[jnp.asarray([0, 2])]), -1, 1).astype(jnp.int32)


def head_blocked(obs) -> jax.Array:
    """A solid block at head height just ahead of the agent (`obs["blocked"]` is the feet's)."""
    off = _ahead(obs)
    return is_solid(obs["surroundings"][1 + off[0], 2, 1 + off[1]])


def can_step_up(obs) -> jax.Array:
    """A jump clears the block ahead of the feet: free above the head, ahead at head height and
    ahead one higher (where the head goes)."""
    off = _ahead(obs)
    s = obs["surroundings"]
    return ~(is_solid(s[1, 3, 1]) | is_solid(s[1 + off[0], 2, 1 + off[1]])
             | is_solid(s[1 + off[0], 3, 1 + off[1]]))


MINE_FEET_PITCH = 45.0
"""Degrees down at which the eye ray meets the block ahead of the feet."""


def manual_move() -> Action:
    """Figure 40's `move to p` (slowly when the goal says so): turn toward the goal, walk
    forward when roughly facing it. When a block is in the way it mines the block ahead at head
    height, else jumps the block at the feet where a jump clears it, else mines that block
    (leaves overhead, a pit's rim), standing still, but never the house's own blocks (it
    side-steps along them, toward the goal's side); it side-steps right as it jumps (a trunk)."""
    lim = constants.TURN_LIMIT

    def fn(obs, bb):
        goal = bb[GOAL]
        _, yaw, _ = towards(obs, goal[:3])
        facing = jnp.abs(yaw) < 45.0
        head, feet = head_blocked(obs), obs["blocked"][0]
        stuck = (feet | head) & facing
        jump = stuck & ~head & can_step_up(obs)
        mine = stuck & ~jump
        house = (obs["aimed_block"] == Block.PLANKS) | (obs["aimed_block"] == Block.DOOR)
        aim = jnp.where(head, 0.0, MINE_FEET_PITCH)
        return act(RUNNING, turn=jnp.clip(yaw, -lim, lim), forward=jnp.where(facing, 1, 0),
                   strafe=jnp.where(jump, 1, jnp.where(mine & house,
                                                       jnp.where(yaw >= 0, 1, -1), 0)),
                   attack=jnp.where(mine & ~house, 1, 0),
                   pitch=jnp.where(mine, jnp.clip(aim - obs["agent_pitch"], -lim, lim),
                                   jnp.clip(-obs["agent_pitch"], -lim, lim)),
                   slow=goal[3] > 0.5, jump=jump)
    return Action("move to goal", fn)


def manual_aim() -> Action:
    """The manual aim: turn and pitch toward the target block's centre (as the thesis's manual
    tree does), standing still."""
    lim = constants.TURN_LIMIT

    def fn(obs, bb):
        _, yaw, pitch = towards(obs, cell_centre(obs["target_cell"]))
        return act(RUNNING, turn=jnp.clip(yaw, -lim, lim), pitch=jnp.clip(pitch, -lim, lim),
                   forward=0, strafe=0)
    return Action("aim at centre", fn)


__all__ = [
    "AIM", "AIMING", "CLOSE", "DOOR_PLANKS", "FORGET_LOG", "GOAL", "HANDOVER", "LOG",
    "LOG_PLANKS", "LOOKING_DOWN", "MINE_FEET_PITCH", "STRAY", "TARGETING_RANGE", "blackboard",
    "body_overlaps_target", "can_step_up", "at_stand", "cell_centre", "gather_goal",
    "goal_distance", "head_blocked", "house_actions", "house_conditions", "manual_aim",
    "manual_move", "movement_goal", "placeable_aimed", "planks_held", "planks_needed",
    "stand_distance", "targeting_keeps",
]
