"""The realistic simulator's contact model, applied in place to a compiled MuJoCo model.

MuJoCo combines the parameters of two touching geoms: with different `geom_priority` the contact takes condim,
friction, solref and solimp from the higher-priority geom; with equal priority it mixes them (friction by
`opt.fricmix`, max by default; solref and solimp by `opt.solmix`, the average by default), so a foot alone can
set neither its contact's friction nor its compliance. Hence:

- Ground friction μ or foot time constant τ: the feet get a priority above every other geom, so every contact of
  a foot takes the foot's own condim, friction, solref and solimp. μ sets the foot's sliding friction (torsional
  and rolling stay the MJCF's); τ sets its solref to (τ, 1), a critically damped pad. With only τ given, the
  foot's MJCF friction then governs its contacts instead of the max of it and the ground's.
- Self-collision: every robot geom joins one group, the trunk (geoms on the trunk body), a leg (the subtree of
  its hip body) or the attached parts (every other body on the trunk: the wheel module), and gets its group's bit
  in contype and the bits of the groups it may touch in conaffinity. MuJoCo collides geoms a and b when
  contype_a & conaffinity_b or contype_b & conaffinity_a, so leg–other leg, leg–trunk and leg–attached collide;
  one leg with itself never (within its joint limits no two of its geoms touch) and the attached parts never
  with the trunk they sit on. The bits the robot had for the world stay, and every robot geom (the wheels too) gets
  them, so it touches the world as the trunk does. MuJoCo drops parent–child body pairs by itself.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from quadcal.robot import LEG_NAMES
from quadcal.errors import BackendError, InputError

if TYPE_CHECKING:
    import mujoco

CONTYPE_BITS = 31  # contype and conaffinity are C ints: bits 0..30
_NOT_ROBOT, _TRUNK, _ATTACHED = -1, len(LEG_NAMES), len(LEG_NAMES) + 1  # body groups; legs are 0..3
_PARTNERS = {_TRUNK: tuple(range(len(LEG_NAMES))), _ATTACHED: tuple(range(len(LEG_NAMES))),
             **{leg: tuple(g for g in range(len(LEG_NAMES)) if g != leg) + (_TRUNK, _ATTACHED)
                for leg in range(len(LEG_NAMES))}}


def apply_contact_model(model: "mujoco.MjModel", *, ground_friction: float | None,
                        foot_solref_timeconst_s: float | None, self_collision: bool) -> None:
    """Set the feet's ground friction μ and pad time constant τ and switch self-collision on, in `model`.

    None (or False) keeps the MJCF's values. Apply once, to a freshly compiled model. Raises InputError for μ not
    finite and ≥ 0, or for τ below twice the physics step (MuJoCo would silently stiffen the pad to 2·timestep)."""
    import mujoco

    feet = np.array([_id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{leg}_foot_geom") for leg in LEG_NAMES])
    if ground_friction is not None and not (math.isfinite(ground_friction) and ground_friction >= 0.0):
        raise InputError(f"simulation.contact.ground_friction_range: ground friction {ground_friction!r} "
                         "is not a finite number >= 0")
    timestep_s = float(model.opt.timestep)
    if foot_solref_timeconst_s is not None and not foot_solref_timeconst_s >= 2.0 * timestep_s:
        raise InputError(f"simulation.contact.foot_solref_timeconst_s: {foot_solref_timeconst_s!r} s is below "
                         f"twice the physics step ({2.0 * timestep_s:g} s), the least MuJoCo resolves")
    if ground_friction is not None or foot_solref_timeconst_s is not None:
        others = np.setdiff1d(np.arange(model.ngeom), feet)
        model.geom_priority[feet] = int(model.geom_priority[others].max(initial=0)) + 1
    if ground_friction is not None:
        model.geom_friction[feet, 0] = ground_friction
    if foot_solref_timeconst_s is not None:
        model.geom_solref[feet] = (foot_solref_timeconst_s, 1.0)
    if self_collision:
        _enable_self_collision(model)


def _id(model: "mujoco.MjModel", kind: "mujoco.mjtObj", name: str) -> int:
    import mujoco

    i = mujoco.mj_name2id(model, kind, name)
    if i < 0:
        raise BackendError(f"MJCF has no {kind.name.removeprefix('mjOBJ_').lower()} '{name}'")
    return i


def _body_groups(model: "mujoco.MjModel") -> np.ndarray:
    """Group of every body: leg index (its hip's subtree), _TRUNK, _ATTACHED (other bodies under the trunk) or
    _NOT_ROBOT. MuJoCo numbers a parent before its children, so one pass in id order inherits the parent's group."""
    import mujoco

    group = np.full(model.nbody, _NOT_ROBOT)
    group[_id(model, mujoco.mjtObj.mjOBJ_BODY, "trunk")] = _TRUNK
    for leg, name in enumerate(LEG_NAMES):
        group[_id(model, mujoco.mjtObj.mjOBJ_BODY, f"{name}_hip")] = leg
    for b in range(1, model.nbody):
        if group[b] == _NOT_ROBOT:
            parent = group[model.body_parentid[b]]
            group[b] = _ATTACHED if parent == _TRUNK else parent
    return group


def _enable_self_collision(model: "mujoco.MjModel") -> None:
    body_group = _body_groups(model)
    geom_group = body_group[model.geom_bodyid]
    robot = np.flatnonzero(geom_group != _NOT_ROBOT)
    world_contype = int(np.bitwise_or.reduce(model.geom_contype[robot]))
    world_conaffinity = int(np.bitwise_or.reduce(model.geom_conaffinity[robot]))
    if world_contype & world_conaffinity:
        raise BackendError("the robot's geoms already collide with each other (self-collision applied before, or "
                           "MJCF contype/conaffinity bits that do it); apply the contact model to a fresh model "
                           "whose robot geoms set contype only")
    used = int(np.bitwise_or.reduce(np.concatenate([model.geom_contype, model.geom_conaffinity])))
    free = [b for b in range(CONTYPE_BITS) if not used >> b & 1]
    if len(free) < len(_PARTNERS):
        raise BackendError(f"the MuJoCo model uses {CONTYPE_BITS - len(free)} of {CONTYPE_BITS} contype bits; "
                           f"self-collision needs {len(_PARTNERS)} free ones")
    bit = {group: 1 << free[i] for i, group in enumerate(sorted(_PARTNERS))}
    for g in robot:
        group = int(geom_group[g])
        model.geom_contype[g] = world_contype | bit[group]
        model.geom_conaffinity[g] = world_conaffinity | sum(bit[p] for p in _PARTNERS[group])
    # The broadphase filters body pairs by these ORs over each body's geoms before it looks at any geom.
    for b in np.flatnonzero(body_group != _NOT_ROBOT):
        geoms = slice(model.body_geomadr[b], model.body_geomadr[b] + model.body_geomnum[b])
        model.body_contype[b] = int(np.bitwise_or.reduce(model.geom_contype[geoms], initial=0))
        model.body_conaffinity[b] = int(np.bitwise_or.reduce(model.geom_conaffinity[geoms], initial=0))
