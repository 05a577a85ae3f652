"""``daiss-viz`` on a synthetic DAISS dataset: the .rrd read back holds the scene, the
phase and the series of each frame of the episode, at the dataset's frames and values."""

from pathlib import Path

import numpy as np
import pytest
import rerun as rr
from rrd_reading import RecordingContents

from lerobot_daiss import features
from lerobot_daiss.control import CommandPathConfig
from lerobot_daiss.geometry import quaternion, segment_distance
from lerobot_daiss.perception import ImagingGeometry, image_point_to_frame
from lerobot_daiss.phases import Phase
from lerobot_daiss.testing.synthetic_dataset import DEFAULT_REPO_ID, make_synthetic_dataset
from lerobot_daiss.viz import entities
from lerobot_daiss.viz.dataset_viz import main
from lerobot_daiss.viz.episode_recording import FILE_BATCHING, batcher_config

EPISODE_LEN = {0: 24, 1: 24}
TRAIN_CONFIG = Path(__file__).parents[2] / "configs" / "train_phase_act.yaml"
WEIGHTS = (1.0, 2.0, 1.0, 2.0)
"""``policy.phase_loss_weights`` of TRAIN_CONFIG."""
FLOAT32 = 2e-6
"""Rerun stores positions and quaternions as float32."""


def nominal_panda_in_fr3(position, quat_wxyz):
    """The needle pose in the FR3 base for the scene's Panda base: (1, 0.4, 0) m, −140° yaw."""
    yaw = np.deg2rad(-140.0)
    rot = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    return position @ rot.T + [1.0, 0.4, 0.0], rot @ quaternion.to_matrix(quat_wxyz)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """The dataset's root (its state listed in reverse order: the view must look names up)
    and, by episode, its columns by name and its .rrd read back."""
    from lerobot.datasets import LeRobotDataset

    root = tmp_path_factory.mktemp("viz") / "ds"
    make_synthetic_dataset(
        root,
        n_episodes=len(EPISODE_LEN),
        episode_len=EPISODE_LEN[0],
        image_shape=(48, 64),
        state_order=features.state_names()[::-1],
    )
    episodes = {}
    for index in EPISODE_LEN:
        rrd = root.parent / f"episode_{index}.rrd"
        main(
            [
                *("--repo-id", DEFAULT_REPO_ID, "--root", str(root)),
                *("--episode-index", str(index), "--save", str(rrd)),
                *("--train-config", str(TRAIN_CONFIG)),
            ]
        )
        dataset = LeRobotDataset(DEFAULT_REPO_ID, root=root, episodes=[index])
        columns = dataset.hf_dataset.with_format("numpy")[:]
        named = {}
        for key in ("observation.state", "action"):
            values = np.stack(columns[key])
            named[key] = dict(zip(dataset.features[key]["names"], values.T, strict=True))
        named["timestamp"] = np.asarray(columns["timestamp"], dtype=float)
        named["ultrasound"] = [
            np.round(dataset[t]["observation.images.ultrasound"].numpy() * 255).transpose(1, 2, 0)
            for t in range(len(dataset))
        ]
        episodes[index] = (named, RecordingContents(rrd))
    return root, episodes


def pose(named, key, arm):
    values = np.stack([named[key][n] for n in features.pose_names(arm)], axis=1)
    return values[:, :3], values[:, 3:]


@pytest.mark.parametrize("episode", list(EPISODE_LEN))
def test_every_frame_of_the_episode_is_logged_on_both_timelines(recorded, episode):
    named, rrd = recorded[1][episode]
    n = EPISODE_LEN[episode]
    per_frame = [
        *entities.TOOL.values(),
        entities.IMAGING_PLANE,
        entities.COLLISION_CYLINDERS,
        entities.PLAN_POINTS,
        entities.COMMANDS,
        entities.PHASE_ID,
        entities.LOSS_WEIGHT,
        entities.CLEARANCE,
        *entities.TIP_MEASURED.values(),
        *entities.TIP_COMMANDED.values(),
        *entities.CAMERA.values(),
    ]
    for entity in per_frame:
        np.testing.assert_array_equal(rrd.frames(entity), np.arange(n), err_msg=entity)
        np.testing.assert_allclose(rrd.timestamps(entity), named["timestamp"], atol=1e-6)
    # The paths: one segment per step, from the previous tool tip to this one (FR3 base).
    probe, _ = pose(named, "observation.state", "probe")
    needle, needle_quat = pose(named, "observation.state", "needle")
    tips = {"probe": probe, "needle": nominal_panda_in_fr3(needle, needle_quat[0])[0]}
    for arm, tip in tips.items():
        frames, strips = rrd.array(entities.PATH[arm], "LineStrips3D:strips")
        np.testing.assert_array_equal(frames, np.arange(1, n))
        np.testing.assert_allclose(strips[:, 0], np.stack([tip[:-1], tip[1:]], 1), atol=1e-5)
    static = {
        entities.WORLD,
        entities.PHANTOM_GEL,
        entities.NEEDLE_SHAFT,
        entities.NEEDLE_TIP,
        *entities.WORKSPACE.values(),
    }
    assert {f"/{e}" for e in static} <= set(rrd.static)


@pytest.mark.parametrize("episode", list(EPISODE_LEN))
def test_imaging_quad_sits_at_the_probe_pose_at_its_true_size(recorded, episode):
    named, rrd = recorded[1][episode]
    position, quat = pose(named, "observation.state", "probe")
    _, translation = rrd.array(entities.TOOL["probe"], "Transform3D:translation")
    _, xyzw = rrd.array(entities.TOOL["probe"], "Transform3D:quaternion")
    np.testing.assert_allclose(translation[:, 0], position, atol=FLOAT32)
    unit = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    np.testing.assert_allclose(np.abs(np.sum(xyzw[:, 0] * unit[:, [1, 2, 3, 0]], 1)), 1, atol=1e-6)

    _, vertices = rrd.array(entities.IMAGING_PLANE, "Mesh3D:vertex_positions")
    geometry = ImagingGeometry(128, 128)
    lateral = geometry.laterals()[[0, -1, -1, 0]]  # top-left, top-right, bottom-right, …
    depth = geometry.depths()[[0, 0, -1, -1]]
    for t in range(EPISODE_LEN[episode]):
        rot = quaternion.to_matrix(unit[t])
        expected = image_point_to_frame(lateral, depth, rot, position[t])  # FR3 base
        np.testing.assert_allclose(vertices[t] @ rot.T + position[t], expected, atol=1e-5)
    # Image span in metres: 40 mm lateral x 60 mm depth (less half a pixel at each edge).
    assert np.ptp(vertices[0][:, 0]) == pytest.approx(0.040 * 127 / 128, abs=1e-6)
    assert np.ptp(vertices[0][:, 2]) == pytest.approx(0.060 * 127 / 128, abs=1e-6)


@pytest.mark.parametrize("episode", list(EPISODE_LEN))
def test_imaging_quad_texture_is_that_frames_image_in_4096_grey_bytes(recorded, episode):
    named, rrd = recorded[1][episode]
    _, formats = rrd.series(entities.IMAGING_PLANE, "Mesh3D:albedo_texture_format")
    _, textures = rrd.series(entities.IMAGING_PLANE, "Mesh3D:albedo_texture_buffer")
    assert len(textures) == EPISODE_LEN[episode]
    # The bound: 64 × 64 texels, one grey byte each: 4 kB a frame (49 kB as RGB at 128 × 128).
    assert {len(texture[0]) for texture in textures} == {4096}
    assert formats[0] == [
        {"width": 64, "height": 64, "pixel_format": None, "color_model": 1, "channel_datatype": 6}
    ]  # ColorModel.L, ChannelDatatype.U8
    for t in (0, EPISODE_LEN[episode] // 2, EPISODE_LEN[episode] - 1):
        texture = np.asarray(textures[t][0], dtype=float).reshape(64, 64)
        # That frame's 128 × 128 image: its luminance, each 2 × 2 block averaged.
        luminance = named["ultrasound"][t] @ [0.299, 0.587, 0.114]
        blocks = luminance.reshape(64, 2, 64, 2).mean(axis=(1, 3))
        np.testing.assert_allclose(texture, blocks, atol=1.0)


@pytest.mark.parametrize("episode", list(EPISODE_LEN))
def test_phase_switches_at_the_datasets_frames_with_its_loss_weight(recorded, episode):
    named, rrd = recorded[1][episode]
    phase = named["observation.state"][features.PHASE_NAME].astype(int)
    switches = np.flatnonzero(np.diff(phase)) + 1
    frames, states = rrd.series(entities.PHASE, "StateChange:state")
    np.testing.assert_array_equal(frames, [0, *switches])
    assert [s[0] for s in states] == [Phase(p).name for p in phase[[0, *switches]]]
    assert len(switches) == 3  # every phase is in the synthetic episode
    _, ids = rrd.array(entities.PHASE_ID, "Scalars:scalars")
    np.testing.assert_array_equal(ids[:, 0], phase)
    _, weights = rrd.array(entities.LOSS_WEIGHT, "Scalars:scalars")
    np.testing.assert_array_equal(weights[:, 0], np.asarray(WEIGHTS)[phase])


def test_commanded_and_measured_tips_and_the_needle_in_the_fr3_base(recorded):
    named, rrd = recorded[1][1]
    for arm in features.ARMS:
        for key, entity in (
            ("observation.state", entities.TIP_MEASURED[arm]),
            ("action", entities.TIP_COMMANDED[arm]),
        ):
            _, scalars = rrd.array(entity, "Scalars:scalars")
            np.testing.assert_allclose(scalars, pose(named, key, arm)[0], atol=1e-9)
    names = rrd.static_value(entities.TIP_MEASURED["needle"], "SeriesLines:names")
    assert names == ["needle.x measured", "needle.y measured", "needle.z measured"]

    position, quat = pose(named, "observation.state", "needle")
    expected, _ = nominal_panda_in_fr3(position, quat[0])
    _, translation = rrd.array(entities.TOOL["needle"], "Transform3D:translation")
    np.testing.assert_allclose(translation[:, 0], expected, atol=FLOAT32)
    command, _ = pose(named, "action", "needle")
    _, points = rrd.array(entities.COMMANDS, "Points3D:positions")
    np.testing.assert_allclose(points[:, 1], nominal_panda_in_fr3(command, quat[0])[0], atol=1e-5)


def test_collision_cylinders_are_the_gates_segments_with_their_clearance(recorded):
    named, rrd = recorded[1][0]
    path = CommandPathConfig()
    probe_p, probe_q = pose(named, "observation.state", "probe")
    needle_p, needle_q = pose(named, "observation.state", "needle")
    _, starts = rrd.array(entities.COLLISION_CYLINDERS, "Capsules3D:translations")
    _, quats = rrd.array(entities.COLLISION_CYLINDERS, "Capsules3D:quaternions")
    _, lengths = rrd.array(entities.COLLISION_CYLINDERS, "Capsules3D:lengths")
    _, clearance = rrd.array(entities.CLEARANCE, "Scalars:scalars")
    for t in range(EPISODE_LEN[0]):
        rot = quaternion.to_matrix(probe_q[t] / np.linalg.norm(probe_q[t]))
        probe = np.asarray(path.probe_segment) @ rot.T + probe_p[t]
        tip, needle_rot = nominal_panda_in_fr3(
            needle_p[t], needle_q[t] / np.linalg.norm(needle_q[t])
        )
        needle = np.asarray(path.needle_segment) @ needle_rot.T + tip
        capsule_rot = quaternion.to_matrix(quats[t][:, [3, 0, 1, 2]])
        ends = starts[t] + capsule_rot[:, :, 2] * lengths[t][:, None]
        np.testing.assert_allclose(starts[t], [probe[0], needle[0]], atol=1e-5)
        np.testing.assert_allclose(ends, [probe[1], needle[1]], atol=1e-5)
        d_min = segment_distance(*probe, *needle)[0]
        threshold = 2 * path.collision_radius + path.collision_clearance
        assert clearance[t, 0] == pytest.approx(d_min - threshold, abs=1e-6)


def test_blueprint_lays_out_the_scene_images_and_series(recorded):
    _, rrd = recorded[1][0]
    views = rrd.blueprint_views
    assert views[entities.WORLD] == "3D"
    assert all(views[entities.CAMERA[c]] == "2D" for c in features.IMAGE_KEYS)
    assert views[entities.PHASE] == "StateTimeline"
    assert all(views[f"plots/{arm}"] == "TimeSeries" for arm in features.ARMS)


def test_a_missing_episode_or_root_is_a_clear_error(recorded, tmp_path, capsys):
    root, _ = recorded
    for argv, message in (
        (["--root", str(root), "--episode-index", "7"], "the dataset has episodes 0–1"),
        (["--root", str(tmp_path / "nowhere"), "--episode-index", "0"], "no LeRobot dataset"),
    ):
        with pytest.raises(SystemExit):
            main(["--repo-id", DEFAULT_REPO_ID, "--save", str(tmp_path / "x.rrd"), *argv])
        assert message in capsys.readouterr().err


def test_a_recording_only_to_files_gathers_bigger_chunks(tmp_path):
    file_sink = rr.FileSink(tmp_path / "episode.rrd")
    assert batcher_config([file_sink]) is FILE_BATCHING
    assert FILE_BATCHING.flush_tick.total_seconds() == 10.0
    viewer = rr.GrpcSink("rerun+http://127.0.0.1:9876/proxy")
    assert batcher_config([file_sink, viewer]) is None  # Rerun's default: frames as they come


def test_a_dataset_without_daiss_features_gets_the_generic_view_and_one_line(tmp_path, capsys):
    """Another robot's dataset: LeRobot's own view, written to --save, with one line naming
    what the DAISS view lacks."""
    from lerobot.datasets import LeRobotDataset

    names = ["joint_1.pos", "joint_2.pos"]
    spec = {"dtype": "float32", "shape": (2,), "names": names}
    dataset = LeRobotDataset.create(
        repo_id="other/robot",
        fps=15,
        features={"observation.state": spec, "action": spec},
        root=tmp_path / "other",
        use_videos=False,
    )
    for t in range(5):
        value = np.full(2, 0.1 * t, dtype=np.float32)
        dataset.add_frame({"observation.state": value, "action": value, "task": "other"})
    dataset.save_episode()
    dataset.finalize()
    out = tmp_path / "generic.rrd"
    main(
        [
            "--repo-id",
            "other/robot",
            "--root",
            str(tmp_path / "other"),
            "--episode-index",
            "0",
            "--save",
            str(out),
        ]
    )
    lines = [line for line in capsys.readouterr().err.splitlines() if "daiss-viz" in line]
    assert len(lines) == 1 and "not a DAISS dataset" in lines[0] and "probe.x" in lines[0]
    contents = RecordingContents(out)
    assert not any(e.startswith(f"/{entities.WORLD}") for e in contents.entities())
    assert {"/state", "/action"} <= contents.entities()  # lerobot-dataset-viz's layout


def test_tool_capsules_are_the_gates_with_the_whole_margin(recorded):
    """The probe head's and needle shaft's capsules are drawn with their own radii where the
    config puts them in each tool-tip frame, and the plotted margin is the smallest
    ``gap − clearance`` over every capsule pair (c with an arm cylinder, the tool clearance
    between tools), computed here from the config alone."""
    named, rrd = recorded[1][0]
    path = CommandPathConfig()
    probe_rows, needle_rows = np.asarray(path.probe_tool), np.asarray(path.needle_tool)
    probe_p, probe_q = pose(named, "observation.state", "probe")
    needle_p, needle_q = pose(named, "observation.state", "needle")
    _, starts = rrd.array(entities.COLLISION_TOOLS, "Capsules3D:translations")
    _, radii = rrd.array(entities.COLLISION_TOOLS, "Capsules3D:radii")
    _, margin = rrd.array(entities.TOOL_MARGIN, "Scalars:scalars")
    for t in range(EPISODE_LEN[0]):
        rot = quaternion.to_matrix(probe_q[t] / np.linalg.norm(probe_q[t]))
        tip, needle_rot = nominal_panda_in_fr3(
            needle_p[t], needle_q[t] / np.linalg.norm(needle_q[t])
        )

        def placed(segment, rows, rot, tip):
            ends = [np.asarray(segment)] + [r[:6].reshape(2, 3) for r in rows]
            return [e @ rot.T + tip for e in ends]

        probe = placed(path.probe_segment, probe_rows, rot, probe_p[t])
        needle = placed(path.needle_segment, needle_rows, needle_rot, tip)
        probe_r = [path.collision_radius, *probe_rows[:, 6]]
        needle_r = [path.collision_radius, *needle_rows[:, 6]]
        np.testing.assert_allclose(starts[t], [c[0] for c in probe[1:] + needle[1:]], atol=1e-5)
        np.testing.assert_allclose(radii[t], [*probe_r[1:], *needle_r[1:]], atol=1e-7)
        expected = min(
            segment_distance(*a, *b)[0]
            - ra
            - rb
            - (path.collision_clearance if 0 in (i, j) else path.tool_clearance)
            for i, (a, ra) in enumerate(zip(probe, probe_r, strict=True))
            for j, (b, rb) in enumerate(zip(needle, needle_r, strict=True))
        )
        assert margin[t, 0] == pytest.approx(expected, abs=1e-6)
