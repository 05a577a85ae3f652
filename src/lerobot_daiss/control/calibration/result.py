"""The saved result of the DAISS calibration, ``BaseToBaseCalibration`` (JSON, validated).

Frames as in `lerobot_daiss.control.calibration.hand_eye`: ``fr3_T_panda`` is the Panda
(needle arm) base in the FR3 (probe arm) base frame, ``flange_T_camera`` each wrist
camera's OpenCV optical frame in its flange frame; metres.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from lerobot_daiss.control.calibration.hand_eye import HAND_EYE_METHODS
from lerobot_daiss.geometry.transform import check_rigid_transform

ARMS = ("probe", "needle")
"""Arms by their tool, as in the feature names: the FR3 holds the probe, the Panda the needle."""

MAX_BASE_DISTANCE_M = 5.0
"""A base-to-base distance beyond this is not a plausible work cell."""
MAX_CAMERA_OFFSET_M = 0.5
"""A wrist camera further than this from its flange is not plausibly on the wrist."""
CALIBRATION_FORMAT_VERSION = 1
_CALIBRATION_KEYS = (
    "format_version",
    "fr3_T_panda",
    "flange_T_camera",
    "method",
    "n_views",
    "residuals",
    "timestamp",
)


def _utc_now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def _plausible_transform(matrix, name: str, max_translation_m: float) -> np.ndarray:
    matrix = check_rigid_transform(np.array(matrix, dtype=float), name)
    distance = float(np.linalg.norm(matrix[:3, 3]))
    if distance > max_translation_m:
        raise ValueError(
            f"{name} translation is {distance:.3f} m, implausibly far "
            f"(more than {max_translation_m} m)"
        )
    matrix.setflags(write=False)
    return matrix


@dataclass(frozen=True, eq=False)
class BaseToBaseCalibration:
    """The persisted result of the DAISS calibration (hand-eye per arm, then eq. 3).

    Saved as JSON (``save``/``load`` take the file path; the Robot passes LeRobot's
    ``<HF_LEROBOT_CALIBRATION>/robots/<robot name>/<id>.json``). Validated on creation,
    so a loaded or saved calibration is always rigid, finite and plausible.
    """

    fr3_T_panda: np.ndarray
    """4×4 pose of the Panda (needle arm) base frame in the FR3 (probe arm) base frame (m)."""
    flange_T_camera: Mapping[str, np.ndarray]
    """Per arm (``"probe"``, ``"needle"``): 4×4 pose of the wrist camera's OpenCV optical
    frame in that arm's flange frame (m)."""
    method: str = "horaud"
    """Hand-eye method (a key of ``HAND_EYE_METHODS``)."""
    n_views: Mapping[str, int] = field(default_factory=dict)
    """Per arm, the board views the hand-eye calibration used (≥ 3)."""
    residuals: Mapping[str, float] = field(default_factory=dict)
    """Named quality figures, units in the name, e.g. ``"probe.reprojection_rms_px"``,
    ``"probe.board_spread_mm"``, ``"probe.board_spread_deg"``; finite and ≥ 0."""
    timestamp: str = field(default_factory=_utc_now)
    """When the calibration was made, ISO 8601 (UTC)."""

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(
            self,
            "fr3_T_panda",
            _plausible_transform(self.fr3_T_panda, "fr3_T_panda", MAX_BASE_DISTANCE_M),
        )
        if not isinstance(self.flange_T_camera, Mapping) or set(self.flange_T_camera) != set(ARMS):
            raise ValueError(f"flange_T_camera must have exactly the arms {ARMS}")
        set_(
            self,
            "flange_T_camera",
            {
                arm: _plausible_transform(
                    self.flange_T_camera[arm], f"flange_T_camera[{arm!r}]", MAX_CAMERA_OFFSET_M
                )
                for arm in ARMS
            },
        )
        if not isinstance(self.method, str) or self.method not in HAND_EYE_METHODS:
            raise ValueError(
                f"unknown hand-eye method {self.method!r}; choose from {list(HAND_EYE_METHODS)}"
            )
        if not isinstance(self.n_views, Mapping) or set(self.n_views) != set(ARMS):
            raise ValueError(f"n_views must have exactly the arms {ARMS}, got {self.n_views!r}")
        n_views = {}
        for arm in ARMS:
            n = self.n_views[arm]
            if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 3:
                raise ValueError(f"n_views[{arm!r}] must be an integer ≥ 3, got {n!r}")
            n_views[arm] = int(n)
        set_(self, "n_views", n_views)
        if not isinstance(self.residuals, Mapping):
            raise ValueError(f"residuals must be a mapping of name → value, got {self.residuals!r}")
        residuals = {}
        for name, value in self.residuals.items():
            if not isinstance(name, str) or isinstance(value, bool):
                raise ValueError(f"residual {name!r}: {value!r} is not a named number")
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"residual {name!r}: {value!r} is not a number") from None
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"residual {name!r} must be finite and ≥ 0, got {value}")
            residuals[name] = value
        set_(self, "residuals", residuals)
        if not isinstance(self.timestamp, str):
            raise ValueError(f"timestamp must be an ISO 8601 string, got {self.timestamp!r}")
        try:
            datetime.fromisoformat(self.timestamp)
        except ValueError:
            raise ValueError(f"timestamp {self.timestamp!r} is not ISO 8601") from None

    def summary(self) -> str:
        """One line for logs: base-to-base translation (m), yaw (deg), residuals."""
        t = self.fr3_T_panda[:3, 3]
        yaw = np.rad2deg(np.arctan2(self.fr3_T_panda[1, 0], self.fr3_T_panda[0, 0]))
        figures = ", ".join(f"{k}={v:.3g}" for k, v in self.residuals.items())
        return (
            f"fr3_T_panda t=({t[0]:.4f}, {t[1]:.4f}, {t[2]:.4f}) m yaw={yaw:.2f} deg; "
            f"{self.method}, views {self.n_views}; {figures}"
        )

    def to_dict(self) -> dict:
        """Plain-JSON form (matrices as nested lists, row-major)."""
        return {
            "format_version": CALIBRATION_FORMAT_VERSION,
            "fr3_T_panda": self.fr3_T_panda.tolist(),
            "flange_T_camera": {arm: self.flange_T_camera[arm].tolist() for arm in ARMS},
            "method": self.method,
            "n_views": dict(self.n_views),
            "residuals": dict(self.residuals),
            "timestamp": self.timestamp,
        }

    @classmethod
    def from_dict(cls, data) -> BaseToBaseCalibration:
        """Inverse of :meth:`to_dict`; ValueError if anything is missing or invalid."""
        if not isinstance(data, Mapping):
            raise ValueError(f"expected a JSON object, got {type(data).__name__}")
        missing = [k for k in _CALIBRATION_KEYS if k not in data]
        if missing:
            raise ValueError(f"missing keys {missing}")
        if data["format_version"] != CALIBRATION_FORMAT_VERSION:
            raise ValueError(
                f"format_version {data['format_version']!r} is not supported "
                f"(expected {CALIBRATION_FORMAT_VERSION})"
            )
        cameras = data["flange_T_camera"]
        if not isinstance(cameras, Mapping):
            raise ValueError("flange_T_camera must be an object keyed by arm")
        try:
            fr3_T_panda = np.array(data["fr3_T_panda"], dtype=float)
            flange_T_camera = {arm: np.array(m, dtype=float) for arm, m in cameras.items()}
        except (TypeError, ValueError) as exc:
            raise ValueError(f"a transform is not a numeric matrix ({exc})") from None
        return cls(
            fr3_T_panda=fr3_T_panda,
            flange_T_camera=flange_T_camera,
            method=data["method"],
            n_views=data["n_views"],
            residuals=data["residuals"],
            timestamp=data["timestamp"],
        )

    def save(self, path: str | os.PathLike) -> Path:
        """Write the calibration as JSON to ``path`` (parent directories are created; the
        file is replaced atomically). Returns the path.

        What is written is validated first, as `load` would (the per-arm mappings can be
        changed after construction): ValueError naming the file, and nothing written, if
        it would not load.
        """
        path = Path(path)
        data = self.to_dict()
        try:
            type(self).from_dict(data)
        except ValueError as exc:
            raise ValueError(f"calibration not saved to {path}: {exc}") from None
        path.parent.mkdir(parents=True, exist_ok=True)
        text = json.dumps(data, indent=2, allow_nan=False) + "\n"
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> BaseToBaseCalibration:
        """Read a calibration saved by :meth:`save`.

        Raises FileNotFoundError if there is no file, and ValueError naming the file for
        anything else wrong with it: not JSON, missing keys, a matrix of the wrong shape,
        non-rigid or non-finite, an implausible base-to-base distance (> 5 m) or camera
        offset (> 0.5 m), a bad method, view count, residual or timestamp.
        """
        path = Path(path)
        raw = path.read_bytes()
        try:
            data = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"calibration file {path}: not valid JSON ({exc})") from None
        try:
            return cls.from_dict(data)
        except ValueError as exc:
            raise ValueError(f"calibration file {path}: {exc}") from None
