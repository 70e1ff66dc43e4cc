"""The command dict a tree tick writes and `step` reads, with one helper per thesis action.

Fields and values follow docs/interfaces.md. Malmö semantics: forward, strafe and attack persist in
the world until a command changes them; `KEEP` leaves them as they are.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

KEEP = -2  # forward/strafe/attack: leave the persisting setting unchanged

Command = dict[str, jax.Array]

_FIELDS = {
    "forward": (jnp.int32, KEEP),
    "strafe": (jnp.int32, KEEP),
    "attack": (jnp.int32, KEEP),
    "jump": (jnp.bool_, False),
    "slow": (jnp.bool_, False),
    "turn": (jnp.float32, 0.0),
    "pitch": (jnp.float32, 0.0),
    "look_at_enemy": (jnp.bool_, False),
    "turn_to_enemy": (jnp.bool_, False),
    "look_at_target": (jnp.bool_, False),
    "select": (jnp.int32, -1),
    "craft": (jnp.int32, -1),
    "place": (jnp.bool_, False),
}
FIELDS = tuple(_FIELDS)
"""Every command field, in a fixed order."""


def noop() -> Command:
    """Every field at its 'no change' value: the world keeps its settings and does nothing new."""
    return {k: jnp.asarray(v, dtype=d) for k, (d, v) in _FIELDS.items()}


def make(**fields: object) -> Command:
    """A command with the given fields set and the rest at their no-op values."""
    unknown = set(fields) - set(_FIELDS)
    if unknown:
        raise KeyError(f"unknown command field(s) {sorted(unknown)}; fields are {FIELDS}")
    cmd = noop()
    for k, v in fields.items():
        cmd[k] = jnp.asarray(v, dtype=_FIELDS[k][0])
    return cmd


def validate(command: Command) -> None:
    """Raise TypeError naming the culprit when a command dict lacks fields or has unknown ones."""
    if not isinstance(command, dict):
        raise TypeError(f"command must be a dict of arrays, got {type(command).__name__}")
    missing = set(_FIELDS) - set(command)
    extra = set(command) - set(_FIELDS)
    if missing or extra:
        raise TypeError(
            f"command fields do not match: missing {sorted(missing)}, unknown {sorted(extra)}"
        )


# One helper per thesis action (trees.md); each returns a full command.
def move_forward() -> Command:
    """`move forward`: walk forward until changed."""
    return make(forward=1)


def move_backward() -> Command:
    """`move backward`."""
    return make(forward=-1)


def stop_move() -> Command:
    """`stop move`: stop forward/backward (and strafe: Malmö's 'stop move' halts the agent)."""
    return make(forward=0, strafe=0)


def move_left() -> Command:
    """`move left`: strafe left until changed."""
    return make(strafe=-1)


def move_right() -> Command:
    """`move right`."""
    return make(strafe=1)


def stop_strafe() -> Command:
    """`stop strafe`."""
    return make(strafe=0)


def start_attack() -> Command:
    """`start attack`: hold the attack button (swings every tick, mines the aimed block)."""
    return make(attack=1)


def stop_attack() -> Command:
    """`stop attack`: release the attack button."""
    return make(attack=0)


def target_enemy() -> Command:
    """`target enemy`: set yaw and pitch to look at the enemy at once (Section 4.1)."""
    return make(look_at_enemy=True)


def turn_towards_enemy() -> Command:
    """`turn towards enemy`: turn toward the enemy by at most the turn limit (Section 5.1)."""
    return make(turn_to_enemy=True)


def jump() -> Command:
    """`jump`: jump this tick if on the ground."""
    return make(jump=True)


# Compass moves relative to the agent's heading, in the order of obs["blocked"].
COMPASS = ("N", "NE", "E", "SE", "S", "SW", "W", "NW")
_COMPASS_SETTINGS = {
    "N": (1, 0),
    "NE": (1, 1),
    "E": (0, 1),
    "SE": (-1, 1),
    "S": (-1, 0),
    "SW": (-1, -1),
    "W": (0, -1),
    "NW": (1, -1),
}


def move(direction: str, slow: bool = False) -> Command:
    """`move d` for a compass direction relative to yaw (N forward, E right): sets both settings."""
    if direction not in _COMPASS_SETTINGS:
        raise ValueError(f"direction must be one of {COMPASS}, got {direction!r}")
    fwd, strafe = _COMPASS_SETTINGS[direction]
    return make(forward=fwd, strafe=strafe, slow=slow)


def compass_settings(index: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(forward, strafe) settings for compass index 0..7 (traced), the order of `COMPASS`."""
    table = jnp.asarray([_COMPASS_SETTINGS[d] for d in COMPASS], jnp.int32)
    row = table[index]
    return row[0], row[1]


def turn(degrees: float) -> Command:
    """`turn left` (negative) / `turn right` (positive) by up to the turn limit this tick."""
    return make(turn=degrees)


def look(pitch_degrees: float) -> Command:
    """`pitch up` (negative) / `pitch down` (positive); `look down` is a large positive value."""
    return make(pitch=pitch_degrees)


def look_at_target() -> Command:
    """Set yaw and pitch to look at the scenario's target point at once."""
    return make(look_at_target=True)


def select(item: int) -> Command:
    """`select b`: select an inventory item by id."""
    return make(select=item)


def craft(recipe: int) -> Command:
    """`craft`: run one recipe (sims.constants.Recipe) if its inputs are in the inventory."""
    return make(craft=recipe)


def place() -> Command:
    """`place`: place the selected block against the aimed face."""
    return make(place=True)
