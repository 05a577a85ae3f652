"""The saved calibration: exact round trip, and every corruption rejected naming the file."""

import json

import numpy as np
import pytest
from calibration_scenes import random_transform
from scipy.spatial.transform import Rotation

from lerobot_daiss.control.calibration import ARMS, BaseToBaseCalibration
from lerobot_daiss.geometry import make_transform


def make_calibration():
    rng = np.random.default_rng(5)
    return BaseToBaseCalibration(
        fr3_T_panda=make_transform(Rotation.from_euler("z", -2.44).as_matrix(), [1.0, 0.4, 0.0]),
        flange_T_camera={arm: random_transform(rng, 0.05) for arm in ARMS},
        method="horaud",
        n_views={"probe": 12, "needle": 11},
        residuals={"probe.reprojection_rms_px": 0.054, "needle.board_spread_mm": 0.04},
    )


def test_calibration_file_round_trip_is_exact(tmp_path):
    calibration = make_calibration()
    path = tmp_path / "robots" / "daiss_follower" / "main.json"  # parents do not exist yet
    assert calibration.save(path) == path
    assert sorted(p.name for p in path.parent.iterdir()) == ["main.json"]  # no temp file left
    loaded = BaseToBaseCalibration.load(path)
    np.testing.assert_array_equal(loaded.fr3_T_panda, calibration.fr3_T_panda)
    for arm in ARMS:
        np.testing.assert_array_equal(loaded.flange_T_camera[arm], calibration.flange_T_camera[arm])
    assert loaded.to_dict() == calibration.to_dict()
    assert loaded.timestamp == calibration.timestamp
    assert "t=(1.0000, 0.4000, 0.0000) m" in loaded.summary()
    # Saving again replaces the file.
    BaseToBaseCalibration(**{**vars(calibration), "method": "tsai"}).save(path)
    assert BaseToBaseCalibration.load(path).method == "tsai"


def _set(keys, value):
    def mutate(data):
        target = data
        for key in keys[:-1]:
            target = target[key]
        target[keys[-1]] = value

    return mutate


def _delete(*keys):
    def mutate(data):
        target = data
        for key in keys[:-1]:
            target = target[key]
        del target[keys[-1]]

    return mutate


def _scale_rotation(data):
    data["fr3_T_panda"][0][:3] = [1.01 * v for v in data["fr3_T_panda"][0][:3]]


CORRUPTIONS = {
    "truncated JSON": (lambda text: text[: len(text) // 2], "not valid JSON"),
    "empty file": (lambda text: "", "not valid JSON"),
    "binary garbage": (lambda text: b"\xff\xfe\x00garbage", "not valid JSON"),
    "not an object": (lambda text: "[1, 2, 3]", "expected a JSON object"),
    "missing key": (_delete("fr3_T_panda"), "missing keys ['fr3_T_panda']"),
    "wrong shape": (_set(["fr3_T_panda"], np.eye(3).tolist()), "4×4"),
    "ragged matrix": (_set(["fr3_T_panda", 1], [1.0, 2.0]), "not a numeric matrix"),
    "text in matrix": (_set(["fr3_T_panda", 0, 0], "one"), "not a numeric matrix"),
    "not rigid": (_scale_rotation, "proper rotation"),
    "bad bottom row": (_set(["fr3_T_panda", 3], [0.0, 0.0, 1.0, 1.0]), "bottom row"),
    "NaN": (_set(["fr3_T_panda", 0, 3], float("nan")), "non-finite"),
    "infinity": (_set(["flange_T_camera", "probe", 1, 3], float("inf")), "non-finite"),
    "bases 10 m apart": (_set(["fr3_T_panda", 0, 3], 10.0), "implausibly far"),
    "camera 2 m off the flange": (
        _set(["flange_T_camera", "needle", 2, 3], 2.0),
        "flange_T_camera['needle'] translation",
    ),
    "missing arm": (_delete("flange_T_camera", "needle"), "exactly the arms"),
    "unknown method": (_set(["method"], "magic"), "unknown hand-eye method"),
    "method not a string": (_set(["method"], ["horaud"]), "unknown hand-eye method"),
    "views not per arm": (_set(["n_views"], [12, 12]), "n_views must have exactly the arms"),
    "too few views": (_set(["n_views", "probe"], 2), "n_views['probe']"),
    "negative residual": (_set(["residuals", "probe.reprojection_rms_px"], -1.0), "≥ 0"),
    "bad timestamp": (_set(["timestamp"], "yesterday"), "not ISO 8601"),
    "future format": (_set(["format_version"], 2), "format_version"),
}


@pytest.mark.parametrize("case", list(CORRUPTIONS), ids=list(CORRUPTIONS))
def test_a_corrupted_calibration_file_is_rejected_naming_the_file(tmp_path, case):
    corrupt, reason = CORRUPTIONS[case]
    path = make_calibration().save(tmp_path / "main.json")
    text = path.read_text()
    if corrupt.__code__.co_varnames[:1] == ("text",):
        text = corrupt(text)
    else:
        data = json.loads(text)
        corrupt(data)
        text = json.dumps(data)
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    with pytest.raises(ValueError) as info:
        BaseToBaseCalibration.load(path)
    message = str(info.value)
    assert str(path) in message
    assert reason in message


def test_a_missing_calibration_file_is_a_file_not_found_error(tmp_path):
    with pytest.raises(FileNotFoundError):
        BaseToBaseCalibration.load(tmp_path / "absent.json")


def test_an_invalid_calibration_cannot_be_made_or_saved(tmp_path):
    good = vars(make_calibration())
    with pytest.raises(ValueError, match="4×4"):
        BaseToBaseCalibration(**{**good, "fr3_T_panda": np.eye(3)})
    with pytest.raises(ValueError, match="non-finite"):
        BaseToBaseCalibration(**{**good, "fr3_T_panda": np.full((4, 4), np.nan)})
    # Saved: the per-arm mappings of a valid calibration can still be changed afterwards
    # (the matrices are read-only, the mapping is not). Saving it over a good file is
    # refused, and the good file is left as it was: loading it gives the good calibration.
    path = make_calibration().save(tmp_path / "main.json")
    saved = path.read_bytes()
    for bad, reason in (
        (np.diag([1.0, 1.0, 2.0, 1.0]), "proper rotation"),  # a scaling, not rigid
        (np.full((4, 4), np.nan), "non-finite"),
    ):
        changed = make_calibration()
        changed.flange_T_camera["needle"] = bad
        with pytest.raises(ValueError, match=reason) as info:
            changed.save(path)
        assert str(path) in str(info.value)
        assert path.read_bytes() == saved
        assert sorted(p.name for p in tmp_path.iterdir()) == ["main.json"]  # no temp file
    loaded = BaseToBaseCalibration.load(path)
    assert loaded.to_dict() == make_calibration().to_dict() | {"timestamp": loaded.timestamp}
