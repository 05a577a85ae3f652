"""The scripted clinician: completes episodes from observations, seeded and reproducible."""

from dataclasses import replace

import numpy as np
import pytest

from lerobot_daiss.clinician.config_clinician import ClinicianConfig
from lerobot_daiss.clinician.lesion_view import (
    largest_section,
    lesion_at_plan,
    lesion_cluster,
    needle_plane_offset,
)
from lerobot_daiss.clinician.scripted_clinician import ScriptedClinician, nominal_fr3_T_panda
from lerobot_daiss.evaluation.expert_eval import run_episode, summarize
from lerobot_daiss.geometry import Pose, quaternion
from lerobot_daiss.perception import TargetDetection, image_point_to_frame
from lerobot_daiss.phases import Phase
from lerobot_daiss.sim.config_simulation import SimulationConfig
from lerobot_daiss.sim.phantom import PhantomSpec
from lerobot_daiss.sim.simulation import DaissSimulation

SMALL_LESION_SEED = 22
"""A 4.5 mm lesion: the final view beside the needle must cut it near its centre."""
SUCCESS_SEEDS = (4, 13, SMALL_LESION_SEED)


@pytest.fixture(scope="module")
def sim():
    return DaissSimulation(SimulationConfig())


@pytest.fixture(scope="module")
def episodes(sim):
    return [run_episode(sim, seed) for seed in SUCCESS_SEEDS]


def _actions(sim, sim_seed, expert_seed, n_steps):
    obs = sim.reset(sim_seed)
    expert = ScriptedClinician(expert_seed, sim.fr3_T_panda)
    expert.reset(obs)
    actions = []
    for _ in range(n_steps):
        actions.append(expert.act(obs))
        sim.apply_action(actions[-1])
        obs = sim.observe()
    return np.array(actions)


def test_nominal_calibration_matches_the_scene(sim):
    sim.reset(3)
    np.testing.assert_allclose(nominal_fr3_T_panda(), sim.fr3_T_panda, atol=1e-9)


@pytest.mark.parametrize("index", range(len(SUCCESS_SEEDS)))
def test_episode_succeeds_within_1_5_mm(episodes, index):
    result = episodes[index]
    assert result["success"], result
    assert result["error_mm"] <= 1.5
    assert result["collisions"] == 0
    assert result["time_s"] <= 45.0


@pytest.mark.parametrize("index", range(len(SUCCESS_SEEDS)))
def test_phases_pass_in_order(episodes, index):
    phases = np.array(episodes[index]["phases"])
    assert phases[0] == Phase.PROBE_POSITIONING
    assert np.all(np.diff(phases) >= 0) and np.all(np.diff(phases) <= 1)
    assert set(phases.tolist()) == {int(p) for p in Phase}


def test_summary_has_the_reported_fields(episodes):
    summary = summarize(episodes)
    assert summary["episodes"] == len(SUCCESS_SEEDS)
    assert summary["success_rate"] == 1.0
    assert set(summary["phase_duration_s"]) == {p.name.lower() for p in Phase}
    assert all(v > 0 for v in summary["phase_duration_s"].values())


def test_same_seed_gives_identical_actions(sim):
    np.testing.assert_array_equal(_actions(sim, 4, 4, 90), _actions(sim, 4, 4, 90))


def test_different_seeds_give_different_actions(sim):
    first, second = _actions(sim, 4, 4, 90), _actions(sim, 4, 5, 90)
    assert np.abs(first - second).max() > 1e-4


def test_small_lesion_seed_has_a_small_lesion():
    assert PhantomSpec.from_seed(SMALL_LESION_SEED).lesion.radius < 0.0023


def test_needle_plane_offset_keeps_a_final_view_of_the_lesion():
    c = ClinicianConfig()
    radii = np.linspace(0.0005, 0.005, 50)
    offsets = np.array([needle_plane_offset(r, c) for r in radii])
    assert np.all(np.diff(offsets) <= 1e-12)  # a larger lesion never needs more offset
    assert offsets[0] == pytest.approx(c.needle_clearance - c.min_view_offset)
    assert offsets[-1] == 0.0  # a large lesion: needle in plane, the full shift is fine
    view = c.needle_clearance - offsets  # final plane offset from the lesion centre
    section = np.sqrt(np.maximum((radii + c.radius_bias) ** 2 - view**2, 0.0))
    between = (offsets > 0) & (offsets < offsets[0])
    assert between.any()
    np.testing.assert_allclose(section[between], c.final_view_radius, rtol=1e-9)
    assert np.all(section[offsets == 0.0] >= c.final_view_radius)


def test_lesion_counts_only_where_the_plan_puts_it(sim):
    obs = sim.reset(4)
    probe = Pose.from_vector(obs.state[:7])
    lateral, depth = 0.002, 0.03
    target = image_point_to_frame(lateral, depth, quaternion.to_matrix(probe.quat), probe.position)
    contact = replace(obs.ultrasound.contact, in_contact=True)

    def seen_at(detected_lateral):
        detection = TargetDetection(True, 1.0, (0.0, 0.0), (detected_lateral, depth), 0.002)
        us = replace(obs.ultrasound, contact=contact, target=detection)
        return lesion_at_plan(us, probe, target, 0.0025)

    assert seen_at(lateral + 0.001)
    assert not seen_at(lateral + 0.005)


def test_needle_holds_still_in_its_own_base_while_the_probe_travels(sim):
    """The measured needle pose is taken to the FR3 base and the command back to the Panda
    base: at the start the needle command is the measured pose (plus tremor)."""
    obs = sim.reset(4)
    expert = ScriptedClinician(4, sim.fr3_T_panda)
    expert.reset(obs)
    action = expert.act(obs)
    measured = Pose.from_vector(obs.state[7:14])
    np.testing.assert_allclose(action[7:10], measured.position, atol=1e-3)
    assert quaternion.angle_between(action[10:14], measured.quat) < 1e-6
    probe_step = np.linalg.norm(action[:3] - obs.state[:3])
    assert 1e-3 < probe_step < 0.06 * 1.25 / 15 + 1e-3  # one frame of travel, plus tremor


def test_lesion_cluster_is_the_structure_seen_over_a_range_of_elevations():
    c = ClinicianConfig()
    elevations = np.linspace(-0.002, 0.002, 9)
    lesion = [(e, 0.002, -0.001 + 1e-4 * i, 0.03) for i, e in enumerate(elevations)]
    speckle = [(-0.009 + 1e-4 * i, 0.0007, 0.006, 0.025) for i in range(3)]  # a patch
    speckle.append((0.006, 0.0007, 0.007, 0.026))  # another patch, at the same image spot
    sightings = speckle + lesion
    cluster = lesion_cluster(sightings, c)
    assert cluster is not None
    np.testing.assert_array_equal(cluster, [False] * len(speckle) + [True] * len(lesion))
    assert lesion_cluster(speckle, c) is None  # a patch alone is not taken for the lesion
    assert lesion_cluster([], c) is None


SMALL_LESION_SWEEP_MM = (
    (2.205, 0.862),
    (2.394, 1.021),
    (2.735, 1.007),
    (2.873, 0.968),
    (3.049, 1.126),
    (3.124, 0.961),
    (3.325, 1.158),
    (3.437, 1.025),
    (3.577, 1.145),
)
"""Seed 22's lesion sightings under MuJoCo 4.1, ``(elevation, radius)`` mm: a 4.5 mm lesion
shows only within ±0.7 mm of its centre (at 2.92 mm), where its radius hardly changes."""


def test_largest_section_of_a_small_lesion_is_the_middle_of_where_it_showed():
    sightings = [(1e-3 * s, 1e-3 * r, 0.0, 0.03) for s, r in SMALL_LESION_SWEEP_MM]
    section = largest_section(sightings)
    # a quadratic fit of these radii peaks far outside them (near 11 mm): not the centre
    assert section.elevation == pytest.approx(0.5 * (2.205e-3 + 3.577e-3))
    assert abs(section.elevation - 2.916e-3) < 0.1e-3
    assert section.radius == pytest.approx(1.158e-3)


def test_largest_section_of_a_large_lesion_is_the_vertex_of_its_radii():
    centre, radius = 0.0012, 0.004
    s = centre + np.linspace(-0.0035, 0.002, 30)  # the sweep stopped short of one side
    radii = np.sqrt(radius**2 - (s - centre) ** 2)
    section = largest_section([(e, r, 0.001, 0.03) for e, r in zip(s, radii, strict=True)])
    assert section.elevation == pytest.approx(centre, abs=1e-6)
    assert section.radius == pytest.approx(radius, rel=1e-3)
    assert section.lateral == pytest.approx(0.001)


MID_SWEEP_SEED = 8
"""The tracker accepts this seed's view while the clinician is still sweeping."""


def test_probe_holds_the_view_from_the_frame_the_tracker_accepts_it(sim):
    """Once the phase is NEEDLE_ALIGNMENT the probe command stays put (tremor only) and the
    needle moves: a demonstration never shows a sweep in that phase."""
    obs = sim.reset(MID_SWEEP_SEED)
    expert = ScriptedClinician(MID_SWEEP_SEED, sim.fr3_T_panda)
    expert.reset(obs)
    actions = []
    while len(actions) < 400 and obs.phase < Phase.NEEDLE_ALIGNMENT:
        actions.append(expert.act(obs))
        sim.apply_action(actions[-1])
        obs = sim.observe()
    assert obs.phase == Phase.NEEDLE_ALIGNMENT
    held = []
    for _ in range(30):
        held.append(expert.act(obs))
        sim.apply_action(held[-1])
        obs = sim.observe()
    held = np.array(held)
    # tremor: std ≤ 0.2 mm per axis, so ≤ 1 mm over 30 frames; a sweep moves ≥ 2 mm/s × 2 s
    assert np.abs(held[:, :3] - held[0, :3]).max() < 0.001
    assert np.linalg.norm(held[-1, 7:10] - held[0, 7:10]) > 0.02


def test_labels_follow_the_phase_whoever_drove_there(sim):
    """Under DAgger the policy may reach a phase the clinician's own steps have not: its
    label is then the next phase's (the needle starts, then inserts)."""
    obs = sim.reset(4)
    expert = ScriptedClinician(4, sim.fr3_T_panda)
    expert.reset(obs)
    expert.act(replace(obs, phase=Phase.NEEDLE_ALIGNMENT))
    assert expert.step.name.startswith("NEEDLE")
    expert.act(replace(obs, phase=Phase.NEEDLE_INSERTION))
    assert expert.step.name == "INSERT"
