"""Reference generation: contact-feasible at κ = 0, periodic, and stored / loaded intact."""

from pathlib import Path

import numpy as np

from quadcal.cimpc import refgen
from quadcal.cimpc.reference import Reference, check_feasibility


def test_trot_reference_is_contact_feasible_and_periodic(trot: Reference) -> None:
    report = check_feasibility(trot)
    assert report.ok(), report.to_dict()
    assert trot.n_knots == 16 and trot.dt_s == 0.05
    np.testing.assert_allclose(trot.q[16], trot.q[0] + trot.shift(), atol=1e-9)
    np.testing.assert_allclose(trot.q[17], trot.q[1] + trot.shift(), atol=1e-9)
    swing_height_m = trot.q[:, 8::3].max()
    assert 0.05 < swing_height_m < 0.12
    lay = trot.dynamics().layout
    gamma = trot.w[:, lay.gamma]
    assert np.all((gamma > 1.0).sum(axis=1) >= 2)  # at least a diagonal pair carries the body


def test_stand_reference_holds_the_weight(stand: Reference) -> None:
    lay = stand.dynamics().layout
    p = stand.params
    total_gamma = stand.w[:, lay.gamma].sum(axis=1)
    np.testing.assert_allclose(total_gamma, (p.body_mass_kg + 4 * p.foot_mass_kg) * p.gravity_m_s2, rtol=1e-6)


def test_save_and_load_round_trip(trot: Reference, tmp_path: Path) -> None:
    trot.save(tmp_path / "trot")
    assert (tmp_path / "trot.npz").exists() and (tmp_path / "trot.json").exists()
    loaded = Reference.load(tmp_path / "trot")
    np.testing.assert_array_equal(loaded.q, trot.q)
    np.testing.assert_array_equal(loaded.w, trot.w)
    assert loaded.env == trot.env
    assert loaded.settings["feasibility"]["max_complementarity"] <= 1e-6


def test_box_climb_and_wall_lean_references_are_feasible(box_climb: Reference) -> None:
    box = box_climb
    assert check_feasibility(box).ok()
    assert not box.periodic
    np.testing.assert_allclose(box.q[-1], box.q[-2], atol=1e-9)  # held static end
    assert box.q[-1, 8] > 0.19 and box.q[-1, 11] > 0.19  # both front feet on the box top
    lean = refgen.wall_lean_reference()
    report = check_feasibility(lean)  # min_slack ≥ 0 includes μγ − Σβ: friction inside the pyramid
    assert report.ok(), report.to_dict()
    lay = lean.dynamics().layout
    assert np.all(lean.w[-1][lay.gamma][4:6] > 5.0)  # both front feet press the wall at the end
    assert np.all(lean.w[-1][lay.gamma][:2] == 0.0)  # and no longer stand on the ground
    np.testing.assert_allclose(lean.q[-1, [6, 9]], 0.25, atol=1e-6)
    assert lean.q[-1, 0] - lean.q[0, 0] < -0.1  # the CoM shifted back onto the rear feet
