"""The emulator places the robot as the experiments do (one standing start, quadcal.model.standing): standing,
the lowest foot sphere touches the ground; for a drop, it is `height` above it, at the drop's attitude."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from quadcal.robot import LEG_NAMES
from quadcal.backends.emulator import WorldSetup, start_pose
from quadcal.backends.mujoco_sim import MujocoBackend
from quadcal.experiments.drop_test import DropTest, DropTestParams
from quadcal.experiments.run_mpc import RunMpc, RunMpcParams
from quadcal.model.standing import FOOT_RADIUS_M


def _lowest_foot_bottom_m(sim: MujocoBackend) -> float:
    """z of the lowest point of the foot spheres, read from the MJCF's own geoms."""
    geoms = [mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_GEOM, f"{leg}_foot_geom") for leg in LEG_NAMES]
    return float(min(sim.data.geom_xpos[g, 2] - sim.model.geom_size[g, 0] for g in geoms))


@pytest.mark.parametrize("height_m", [0.0, 0.3])
def test_feet_start_on_the_ground_or_height_above_it(a1_rw_profile_file, height_m):
    profile = a1_rw_profile_file.profile
    world = WorldSetup("stand") if height_m == 0 else WorldSetup("drop", height_m=height_m, pitch_rad=0.0)
    sim = MujocoBackend(profile, start=start_pose(profile, world))
    assert _lowest_foot_bottom_m(sim) == pytest.approx(height_m, abs=1e-6)
    geom = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_GEOM, "FR_foot_geom")
    assert sim.model.geom_size[geom, 0] == FOOT_RADIUS_M


def test_emulator_starts_where_the_experiments_start(a1_rw_profile_file):
    profile = a1_rw_profile_file.profile
    assert start_pose(profile, WorldSetup("stand")) == RunMpc(RunMpcParams()).start_pose(a1_rw_profile_file)
    drop = DropTest(DropTestParams(height_m=0.5, roll_rad=0.1, pitch_rad=0.6)).start_pose(a1_rw_profile_file)
    em = start_pose(profile, WorldSetup("drop", height_m=0.5, roll_rad=0.1, pitch_rad=0.6))
    assert em == drop
    assert np.allclose(em.base_rpy_rad, (0.1, 0.6, 0.0))
