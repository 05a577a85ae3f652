"""``daiss-viz``: one episode of a DAISS LeRobot dataset in Rerun, as the DAISS view.

    daiss-viz --repo-id daiss/sim_demos --root data/sim_demos --episode-index 0 \\
        --save episode_0.rrd --train-config configs/train_phase_act.yaml
    daiss-viz --repo-id daiss/sim_demos --root data/sim_demos --episode-index 0 --web

A dataset without DAISS's state and action names gets LeRobot's generic view
(``lerobot-dataset-viz``'s, written to ``--save`` or beside the dataset) and one line saying
what is missing. With neither ``--save`` nor ``--web`` it opens Rerun's native viewer.
``--web`` runs Rerun's web viewer and its gRPC server until Ctrl-C. Either listens on
127.0.0.1 only
(`viz.viewer`: ultrasound images are patient data); from another machine, forward the
ports over SSH. The dataset
arguments are ``lerobot-dataset-viz``'s; the timelines are the dataset's ``frame_index``
and ``timestamp``.

The dataset does not store the base-to-base calibration: the Panda base is drawn at the
simulated scene's nominal pose unless ``--calibration`` names the calibration JSON the
episode was recorded with (`BaseToBaseCalibration`).
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import rerun as rr
import yaml

from lerobot_daiss import features
from lerobot_daiss.perception import ImagingGeometry
from lerobot_daiss.viz.blueprint import daiss_blueprint
from lerobot_daiss.viz.episode_recording import batcher_config
from lerobot_daiss.viz.frame_logger import DaissFrameLogger, tool_poses
from lerobot_daiss.viz.scene import SceneGeometry
from lerobot_daiss.viz.viewer import LOCALHOST, sigterm_deferred, start_viewer, stop_viewer

logger = logging.getLogger(__name__)

APPLICATION_ID = "daiss-viz"


@dataclass(frozen=True)
class EpisodeTable:
    """The non-image columns of one episode, vectors in the package's feature order."""

    frame_index: np.ndarray
    """(T,) int."""
    timestamp: np.ndarray
    """(T,) s since the episode's first frame."""
    state: np.ndarray
    """(T, 35) ``observation.state`` in `features.state_names` order."""
    action: np.ndarray
    """(T, 14) in `features.action_names` order."""


def reorder(
    values: np.ndarray, names: Sequence[str], wanted: Sequence[str], key: str
) -> np.ndarray:
    """Columns of ``values`` (T, len(names)) rearranged to the order of ``wanted``; a
    dataset's ``names`` may list the DAISS features in any order."""
    position = {name: i for i, name in enumerate(names)}
    missing = [name for name in wanted if name not in position]
    if missing:
        raise ValueError(f"the dataset's {key} has no {', '.join(missing)}: not a DAISS dataset")
    return np.asarray(values, dtype=float)[:, [position[name] for name in wanted]]


def episode_table(dataset) -> EpisodeTable:
    """The frame index, timestamp, state and action of a LeRobotDataset opened on one
    episode (``episodes=[i]``)."""
    columns = dataset.hf_dataset.with_format("numpy")[:]
    vectors = {}
    for key, wanted in (
        ("observation.state", features.state_names()),
        ("action", features.action_names()),
    ):
        if key not in dataset.features:
            raise ValueError(f"the dataset has no {key!r} feature: not a DAISS dataset")
        names = dataset.features[key].get("names") or []
        vectors[key] = reorder(np.stack(columns[key]), names, wanted, key)
    return EpisodeTable(
        np.asarray(columns["frame_index"], dtype=int),
        np.asarray(columns["timestamp"], dtype=float),
        vectors["observation.state"],
        vectors["action"],
    )


def dataset_cameras(dataset) -> list[str]:
    """The DAISS cameras (`features.IMAGE_KEYS`) the dataset has."""
    keys = set(dataset.meta.camera_keys)
    return [c for c in features.IMAGE_KEYS if features.image_feature_key(c) in keys]


def episode_images(dataset, batch_size: int = 32) -> Iterator[dict[str, np.ndarray]]:
    """Each frame's DAISS camera images, uint8 ``(H, W, 3)`` by camera name, decoded by
    LeRobot (its float ``(C, H, W)`` in [0, 1] scaled back to 8 bits)."""
    import torch.utils.data

    cameras = dataset_cameras(dataset)
    for batch in torch.utils.data.DataLoader(dataset, batch_size=batch_size):
        frames = {
            camera: np.round(batch[features.image_feature_key(camera)].numpy() * 255.0)
            .astype(np.uint8)
            .transpose(0, 2, 3, 1)
            for camera in cameras
        }
        for i in range(len(batch["index"])):
            yield {camera: images[i] for camera, images in frames.items()}


def log_episode(
    recording: rr.RecordingStream,
    dataset,
    phase_loss_weights: Sequence[float] | None = None,
    fr3_T_panda: np.ndarray | None = None,
    batch_size: int = 32,
) -> int:
    """Log the episode ``dataset`` is opened on to ``recording``; returns its frame count.

    The scene is `SceneGeometry.for_recording` on the first frame's poses (``fr3_T_panda``
    None: the nominal one); ``phase_loss_weights`` as in `DaissFrameLogger`.
    """
    table = episode_table(dataset)
    first = tool_poses(table.state[0])
    ultrasound = dataset.features.get(features.image_feature_key("ultrasound"))
    us_shape = ImagingGeometry().shape if ultrasound is None else ultrasound["shape"][:2]
    scene = SceneGeometry.for_recording(first["probe"], first["needle"], us_shape, fr3_T_panda)
    frame_logger = DaissFrameLogger(recording, scene, phase_loss_weights)
    frame_logger.log_static()
    for t, images in enumerate(episode_images(dataset, batch_size)):
        frame_logger.log_frame(
            table.frame_index[t], table.timestamp[t], table.state[t], table.action[t], images
        )
    return len(table.frame_index)


def phase_loss_weights(train_config: str | Path) -> list[float]:
    """``policy.phase_loss_weights`` of a ``lerobot-train`` config file (YAML or JSON) of a
    PhaseACT policy; PhaseACT's default when the file leaves it unset."""
    config = yaml.safe_load(Path(train_config).read_text()) or {}
    policy = config.get("policy") or {}
    if policy.get("type") != "phase_act":
        raise ValueError(f"{train_config}: policy.type is {policy.get('type')!r}, not 'phase_act'")
    weights = policy.get("phase_loss_weights")
    if weights is None:
        from lerobot_daiss.policies.phase_act.configuration_phase_act import PhaseACTConfig

        field = next(f for f in fields(PhaseACTConfig) if f.name == "phase_loss_weights")
        weights = field.default_factory()
    return [float(w) for w in weights]


def missing_daiss_features(dataset) -> str | None:
    """What keeps ``dataset`` from the DAISS view (its state and action must carry the DAISS
    names, in any order), or None."""
    for key, wanted in (
        ("observation.state", features.state_names()),
        ("action", features.action_names()),
    ):
        if key not in dataset.features:
            return f"the dataset has no {key!r} feature"
        names = set(dataset.features[key].get("names") or [])
        missing = [name for name in wanted if name not in names]
        if missing:
            return f"the dataset's {key} has no {', '.join(missing[:3])}" + (
                f" (and {len(missing) - 3} more)" if len(missing) > 3 else ""
            )
    return None


def write_generic_view(dataset, episode_index: int, save: Path | None, batch_size: int) -> Path:
    """LeRobot's own view of one episode (`lerobot_dataset_viz.visualize_dataset`), written
    to ``save`` (or ``<dataset root>/viz/<repo>_episode_<i>.rrd``); returns the file. Only
    to a file: LeRobot's viewer modes listen on every interface."""
    from lerobot.scripts.lerobot_dataset_viz import visualize_dataset

    out = (
        save
        or Path(dataset.root)
        / "viz"
        / f"{dataset.repo_id.replace('/', '_')}_episode_{episode_index}.rrd"
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    written = visualize_dataset(
        dataset, episode_index, batch_size=batch_size, save=True, output_dir=out.parent
    )
    Path(written).replace(out)
    return out


def open_episode(repo_id: str, root: str | None, episode_index: int):
    """The LeRobotDataset of one episode; ValueError saying what is missing otherwise."""
    from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata

    if root is not None and not (Path(root) / "meta" / "info.json").is_file():
        raise ValueError(f"no LeRobot dataset at --root {root} (no meta/info.json)")
    total = LeRobotDatasetMetadata(repo_id, root=root).total_episodes
    if not 0 <= episode_index < total:
        raise ValueError(f"--episode-index {episode_index}: the dataset has episodes 0–{total - 1}")
    return LeRobotDataset(repo_id, root=root, episodes=[episode_index])


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repo-id", required=True, help="dataset repo id, e.g. daiss/sim_demos")
    parser.add_argument("--root", default=None, help="local dataset directory")
    parser.add_argument("--episode-index", type=int, required=True)
    parser.add_argument("--save", type=Path, default=None, metavar="FILE.rrd")
    parser.add_argument("--web", action="store_true", help="serve Rerun's web viewer (localhost)")
    parser.add_argument("--web-port", type=int, default=9090)
    parser.add_argument("--grpc-port", type=int, default=9876)
    parser.add_argument(
        "--train-config", type=Path, default=None, help="plot its policy.phase_loss_weights"
    )
    parser.add_argument(
        "--calibration", type=Path, default=None, help="BaseToBaseCalibration JSON (fr3_T_panda)"
    )
    parser.add_argument("--batch-size", type=int, default=32, help="frames decoded at a time")
    args = parser.parse_args(argv)
    try:
        dataset = open_episode(args.repo_id, args.root, args.episode_index)
        weights = phase_loss_weights(args.train_config) if args.train_config else None
        fr3_T_panda = None
        if args.calibration is not None:
            from lerobot_daiss.control.calibration import BaseToBaseCalibration

            fr3_T_panda = BaseToBaseCalibration.load(args.calibration).fr3_T_panda
    except (ValueError, FileNotFoundError) as error:
        parser.error(str(error))
    missing = missing_daiss_features(dataset)
    if missing is not None:
        out = write_generic_view(dataset, args.episode_index, args.save, args.batch_size)
        print(
            f"daiss-viz: {missing}, not a DAISS dataset: wrote LeRobot's generic view to {out} "
            f"(open it with: rerun {out})",
            file=sys.stderr,
        )
        return

    sinks, web_viewer, recording = [], None, None
    if args.save is not None:
        args.save.parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(args.save))
    if args.web:  # from here on a SIGTERM unwinds through `finally`, which stops the viewer
        signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    try:
        if args.web:
            with sigterm_deferred():  # one arriving inside Popen would orphan the viewer
                web_viewer, url = start_viewer(
                    "--serve-web", f"--web-viewer-port={args.web_port}", port=args.grpc_port
                )
            print(f"web viewer: http://{LOCALHOST}:{args.web_port}/?url={url}")
        elif args.save is None:  # the native viewer, left open
            _, url = start_viewer(port=args.grpc_port)
        if args.web or args.save is None:
            sinks.append(rr.GrpcSink(url))
        recording = rr.RecordingStream(APPLICATION_ID, batcher_config=batcher_config(sinks))
        recording.set_log_time_enabled(False)
        blueprint = daiss_blueprint(dataset_cameras(dataset), dataset.fps)
        recording.set_sinks(*sinks, default_blueprint=blueprint)
        start = time.perf_counter()
        n_frames = log_episode(recording, dataset, weights, fr3_T_panda, args.batch_size)
        recording.flush()
        logger.info("logged %d frames in %.1f s", n_frames, time.perf_counter() - start)
        if args.save is not None:
            print(f"wrote {args.save} ({n_frames} frames)")
        if web_viewer is not None:
            print("serving on localhost; Ctrl-C to stop")
            web_viewer.wait()
    except KeyboardInterrupt:
        pass
    finally:
        if recording is not None:
            recording.disconnect()
        if web_viewer is not None:
            stop_viewer(web_viewer)


if __name__ == "__main__":
    main()
