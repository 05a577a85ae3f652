"""Per-frame tables PhaseACT reads once from its local training dataset.

LeRobot's training batch carries the observation of a chunk's first frame only. PhaseACT
needs three things about *other* frames, which it looks up by the global frame ``index``
instead of asking LeRobot for them (``observation_delta_indices`` would decode that many
extra frames of every camera):

* the phase of every step of the action chunk (the dynamic mask loss);
* the measured tool-tip positions some frames back (the motion history);
* the first frame of each frame's episode (the history stops there, as at inference).

Only the ``index``, ``episode_index``, ``observation.state`` and ``action`` columns of the
dataset's parquet files are read. The same pass gives the normalisation statistics of the
actions relative to the measured tool pose (LeRobot's ``compute_relative_action_stats``).
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch
from lerobot.datasets.compute_stats import compute_relative_action_stats
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import Tensor

from lerobot_daiss.features import PHASE_NAME
from lerobot_daiss.phases import N_PHASES

STAT_KEYS = ("mean", "std", "min", "max")
"""The statistics of the relative actions kept in the config (what LeRobot's normalizers use)."""


class FrameTables(NamedTuple):
    """Tables indexed by the global frame ``index`` (rows of absent indices are unused)."""

    phase: Tensor
    """Phase id of each frame (int64, −1 where no frame has that index)."""
    tool_positions: Tensor
    """Measured tool-tip positions ``probe.xyz, needle.xyz`` (float32 (N, 6), m; each in its
    arm's base frame)."""
    episode_start: Tensor
    """Global index of the first frame of each frame's episode (int64)."""


def read_frame_columns(dataset_meta) -> dict[str, np.ndarray]:
    """The four columns of every frame, sorted by ``index`` (read once, used by both tables)."""
    import pyarrow.parquet as pq

    root = Path(dataset_meta.root)
    paths = sorted(
        {root / dataset_meta.get_data_file_path(ep) for ep in range(dataset_meta.total_episodes)}
    )
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        raise FileNotFoundError(f"PhaseACT reads per-frame tables from local data files: {missing}")
    columns = ["index", "episode_index", OBS_STATE, ACTION]
    tables = [pq.read_table(p, columns=columns) for p in paths]
    out = {c: np.concatenate([t[c].to_numpy() for t in tables]) for c in columns[:2]}
    for c in columns[2:]:
        out[c] = np.concatenate(
            [np.stack(t[c].to_numpy(zero_copy_only=False)) for t in tables]
        ).astype(np.float32)
    order = np.argsort(out["index"], kind="stable")
    return {k: v[order] for k, v in out.items()}


def _position_columns(state_names: list[str], tools: tuple[str, ...]) -> list[int]:
    names = [f"{tool}.{axis}" for tool in tools for axis in "xyz"]
    missing = [n for n in names if n not in state_names]
    if missing:
        raise ValueError(f"the motion history needs the state entries {missing}")
    return [state_names.index(n) for n in names]


def frame_tables_from_dataset(
    dataset_meta,
    state_names: list[str],
    tools: tuple[str, ...] = ("probe", "needle"),
    columns: dict[str, np.ndarray] | None = None,
) -> FrameTables:
    """Read the tables of a local LeRobot dataset (see the module docstring); ``columns``:
    `read_frame_columns` already read."""
    columns = read_frame_columns(dataset_meta) if columns is None else columns
    index = columns["index"]
    phase = np.rint(columns[OBS_STATE][:, state_names.index(PHASE_NAME)])
    if not np.all((phase >= 0) & (phase < N_PHASES)):
        raise ValueError(f"dataset '{PHASE_NAME}' values outside 0..{N_PHASES - 1}")
    size = int(index.max()) + 1
    phase_table = torch.full((size,), -1, dtype=torch.long)
    phase_table[torch.from_numpy(index)] = torch.from_numpy(phase.astype(np.int64))
    positions = torch.zeros(size, 3 * len(tools))
    positions[torch.from_numpy(index)] = torch.from_numpy(
        columns[OBS_STATE][:, _position_columns(state_names, tools)]
    )
    episodes = columns["episode_index"]
    first = np.r_[True, episodes[1:] != episodes[:-1]]
    starts = np.maximum.accumulate(np.where(first, index, 0))
    start_table = torch.zeros(size, dtype=torch.long)
    start_table[torch.from_numpy(index)] = torch.from_numpy(starts.astype(np.int64))
    return FrameTables(phase_table, positions, start_table)


def relative_action_stats(
    dataset_meta,
    chunk_size: int,
    exclude: list[str],
    columns: dict[str, np.ndarray] | None = None,
) -> dict[str, list[float]]:
    """Statistics of the actions minus the measured state of each chunk's first frame, over
    every chunk inside one episode (LeRobot's ``compute_relative_action_stats``); names
    matching ``exclude`` stay absolute."""
    columns = read_frame_columns(dataset_meta) if columns is None else columns
    stats = compute_relative_action_stats(
        hf_dataset=columns,
        features=dataset_meta.features,
        chunk_size=chunk_size,
        exclude_joints=exclude,
    )
    return {k: np.asarray(stats[k], dtype=float).tolist() for k in STAT_KEYS}
