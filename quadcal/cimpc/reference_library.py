"""The CI-MPC references a robot tracks: their names, where they are stored, how they are made for a profile.

A reference is made offline (quadcal.cimpc.refgen, thesis §3.6.1) for the centroidal model of the
profile's robot: body mass m_b = M − 4 m_f, with M the robot's total mass and m_f the reference's foot
mass (0.2 kg), so that the model weighs what the robot weighs, and the composite inertia of the whole
robot about its CoM in the stand pose, in base axes (RobotKinematics). It is stored as
models/references/<name>.npz + .json, shipped with the repository so that a run never depends on files
made elsewhere, and loaded by name or path. A run refuses a reference made for another mass or inertia.

Names: stand, trot (in place), trot-<speed>mmps (e.g. trot-200mmps for 0.2 m/s; no dots, which would
read as file suffixes), box-climb, wall-lean.
The A1's box is 0.1 m high, not the 0.2 m of ContactImplicitMPC.jl: with 0.2 + 0.2 m legs whose knees
point backward and hips 0.32 m up, a foot on a 0.2 m box puts the knee below the box top and the calf
on the box edge.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from quadcal.cimpc.model import CentroidalParams
from quadcal.errors import InputError
from quadcal.model.kinematics import RobotKinematics
from quadcal.profile import Profile
from quadcal.resources import data_root

if TYPE_CHECKING:  # the CLI imports this module for POLICIES: keep scipy out until a reference is needed
    from quadcal.cimpc.reference import Reference

POLICIES = ("trot", "box-climb", "wall-lean", "stand")
DT_S = 0.05
FOOT_MASS_KG = CentroidalParams().foot_mass_kg
BOX_HEIGHT_M = 0.1
BOX_EDGE_X_M = 0.25
WALL_X_M = 0.25
MASS_TOLERANCE_KG = 1e-3
INERTIA_TOLERANCE_KGM2 = 1e-4


def reference_name(policy: str, speed_m_s: float = 0.0) -> str:
    """The stored name of a policy's reference: the trot's includes a non-zero speed in mm/s (trot-200mmps)."""
    if policy not in POLICIES:
        raise InputError(f"--policy: expected one of {', '.join(POLICIES)}, got {policy!r}")
    return f"trot-{round(speed_m_s * 1e3):d}mmps" if policy == "trot" and speed_m_s != 0.0 else policy


def references_dir() -> Path:
    """models/references of the data root (the repository, or an installed package's data)."""
    return data_root() / "models" / "references"


def centroidal_params(profile: Profile, foot_mass_kg: float = FOOT_MASS_KG) -> CentroidalParams:
    """The centroidal model of the profile's robot: m_b = M − 4 m_f and the stand-pose composite inertia."""
    kin = RobotKinematics(profile)
    q_stand = np.tile(profile.gains.stand_q_rad, 4)
    return CentroidalParams(body_mass_kg=kin.mass_kg - 4 * foot_mass_kg,
                            body_inertia_kgm2=kin.composite_inertia_base(q_stand), foot_mass_kg=foot_mass_kg)


def make_reference(policy: str, speed_m_s: float, profile: Profile) -> Reference:
    """Optimize the policy's reference for the profile's robot (raises SolverFailed when infeasible)."""
    from quadcal.cimpc import refgen

    name = reference_name(policy, speed_m_s)
    params = centroidal_params(profile)
    if policy == "trot":
        ref = refgen.trot_reference(DT_S, speed_m_s=speed_m_s, params=params)
    elif policy == "box-climb":
        ref = refgen.box_climb_reference(DT_S, BOX_HEIGHT_M, BOX_EDGE_X_M, params=params)
    elif policy == "wall-lean":
        ref = refgen.wall_lean_reference(DT_S, WALL_X_M, params=params)
    else:
        ref = refgen.stand_reference(DT_S, params=params)
    ref.name = name
    ref.settings["profile"] = profile.name
    return ref


def resolve(name_or_path: str) -> Path:
    """A reference's base path (no suffix): an existing file as given, else a name in models/references."""
    given = Path(name_or_path).with_suffix("")
    for base in (given, references_dir() / name_or_path):
        if base.with_suffix(".npz").is_file() and base.with_suffix(".json").is_file():
            return base
    known = sorted(p.stem for p in references_dir().glob("*.npz"))
    raise InputError(f"no CI-MPC reference {name_or_path!r} (a path to .npz + .json, or one of "
                     f"{', '.join(known) or 'none'} in {references_dir()}); make one with "
                     "`quadcal run-cimpc --make-reference POLICY [--speed V]`")


def load_reference(name_or_path: str) -> Reference:
    """Read a stored reference by name or path."""
    from quadcal.cimpc.reference import Reference

    return Reference.load(resolve(name_or_path))


def check_params(ref: Reference, profile: Profile) -> None:
    """Refuse a reference whose centroidal mass or inertia is not the profile robot's."""
    expected = centroidal_params(profile, ref.params.foot_mass_kg)
    mass_error = abs(ref.params.body_mass_kg - expected.body_mass_kg)
    inertia_error = float(np.abs(np.asarray(ref.params.body_inertia_kgm2) - expected.body_inertia_kgm2).max())
    if mass_error > MASS_TOLERANCE_KG or inertia_error > INERTIA_TOLERANCE_KGM2:
        raise InputError(
            f"reference {ref.name!r} was made for a body of {ref.params.body_mass_kg:.3f} kg, but profile "
            f"'{profile.name}' maps to {expected.body_mass_kg:.3f} kg (inertia differs by up to "
            f"{inertia_error:.2e} kg m²): make one with `quadcal run-cimpc --make-reference POLICY "
            f"--profile {profile.name} --out-reference PATH` and run it with --reference PATH")
