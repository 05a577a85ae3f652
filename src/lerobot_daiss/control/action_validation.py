"""What a 14-D action (`features.action_names`) must be before it reaches the command path:
the one check behind `DaissFollower.send_action` (a dict by name) and the gym env's `step`
(an array), and the rate-limited log of what they reject.

Each value must be one real number: a Python ``int`` or ``float`` (any `numbers.Real`), a
numpy integer or floating scalar, or a numpy array or torch tensor of one element with an
integer or floating dtype (LeRobot hands ``float``s, or 0-d tensors when it replays a
dataset). Rejected, with a `RejectedAction` naming the key, the problem and the fix:

* anything else: strings (never parsed, ``"0.5"`` included), ``None``, containers, bools
  (a flag is no coordinate), complex numbers, ``Decimal``, arrays of another size or dtype;
* NaN and ±inf, and values no float holds (``10**400``; a long double beyond float64);
* a quaternion too short to give an orientation (`geometry.quaternion.MIN_NORM`);
* for a dict: a missing key or an unknown one (a misnamed key usually means a policy or
  dataset made for another robot, so nothing is guessed).

Huge finite values are no error here: the command path saturates a position to the
workspace box (counted in ``clamped_commands``) and normalises a quaternion of any finite
magnitude.
"""

from __future__ import annotations

import logging
import numbers
import reprlib
import sys
from collections.abc import Mapping

import numpy as np

from lerobot_daiss import features
from lerobot_daiss.geometry.quaternion import as_unit_quaternion

LOG_EVERY = 100
"""Besides the first rejection of each kind, every this-many-th rejection is logged."""
_REAL_DTYPE_KINDS = "iuf"
"""numpy dtype kinds of real numbers: signed and unsigned integers, floating point."""
_POSITION_FIELDS = ("x", "y", "z")


class RejectedAction(ValueError):
    """An action refused before the command path: ``key`` (an action name, or ``action``
    for the whole action) and ``problem`` (a few words, never the value) are its kind in
    the log; the message names the key, the problem and the fix."""

    def __init__(self, key: str, problem: str, message: str):
        super().__init__(message)
        self.key = key
        self.problem = problem


def action_from_mapping(action) -> np.ndarray:
    """The float64 ``(14,)`` vector of an action given by name, as `DaissFollower.
    send_action` takes it; raises `RejectedAction` for a non-dict, missing or unknown keys,
    or any bad value (the first one named in full, the others listed)."""
    names = features.action_names()
    if not isinstance(action, Mapping):
        raise RejectedAction(
            "action",
            "not a dict",
            f"action is {_describe(action)}, not a dict: send a dict from the 14 names of "
            "robot.action_features to floats",
        )
    missing = [n for n in names if n not in action]
    if missing:
        raise RejectedAction(
            "action",
            "missing keys",
            f"action is missing {missing}: send all 14 names of robot.action_features",
        )
    known = set(names)
    unknown = [k for k in action if k not in known]
    if unknown:
        raise RejectedAction(
            "action",
            "unknown keys",
            f"action has unknown keys {reprlib.repr(unknown)}: send exactly the 14 names of "
            "robot.action_features (a misnamed key usually means a policy or dataset made "
            "for another robot)",
        )
    return _checked_vector(_values(action[n] for n in names))


def action_from_array(action) -> np.ndarray:
    """The float64 ``(14,)`` vector of an action given as 14 values in
    `features.action_names` order, as the gym env takes it: a numpy array (or anything
    numpy reads as one, e.g. a CPU tensor) of an integer or floating dtype, or a list or
    tuple whose every element is one real number (checked one by one: numpy would turn
    ``True`` or a mix with ``None`` into numbers or objects).

    A wrong shape raises ValueError; a wrong dtype or value raises `RejectedAction`.
    """
    n = len(features.action_names())
    try:
        array = np.asarray(action)
    except ValueError:  # a ragged sequence
        raise ValueError(f"action must have shape ({n},), got a ragged sequence") from None
    except (TypeError, RuntimeError) as exc:  # e.g. a bfloat16 or CUDA tensor
        raise RejectedAction(
            "action",
            "not readable",
            f"action cannot be read as an array ({exc}): send a float array of shape ({n},)",
        ) from None
    if array.shape != (n,):
        raise ValueError(f"action must have shape ({n},), got {array.shape}")
    if isinstance(action, list | tuple):
        return _checked_vector(_values(action))
    if array.dtype.kind not in _REAL_DTYPE_KINDS:
        raise RejectedAction(
            "action",
            "dtype",
            f"action has dtype {array.dtype}, not of real numbers: send a float32 or "
            f"float64 array of shape ({n},)",
        )
    with np.errstate(over="ignore"):  # a long double beyond float64 becomes inf: refused
        return _checked_vector(array.astype(np.float64))


class RejectionLog:
    """Counts rejected actions and logs them, one warning line each at most: the first
    rejection of each kind (key and problem), then every `LOG_EVERY`-th, so a policy
    streaming bad actions gives a handful of lines, not one a frame. Every line has the
    running count and how many rejections went unlogged since the line before."""

    def __init__(self, logger: logging.Logger, source: str):
        self.count = 0
        """Rejections so far."""
        self._logger = logger
        self._source = source
        self._kinds: set[tuple[str, str]] = set()
        self._unlogged = 0

    def reject(self, error: ValueError) -> None:
        """Count one rejected action, and log ``error`` (its message names the problem) if
        its kind is new or its count a multiple of `LOG_EVERY`. An error that is no
        `RejectedAction` (the command path's own refusal) is of one kind."""
        self.count += 1
        if isinstance(error, RejectedAction):
            kind = (error.key, error.problem)
        else:
            kind = ("command path", "")
        if kind in self._kinds and self.count % LOG_EVERY:
            self._unlogged += 1
            return
        self._kinds.add(kind)
        unlogged = f" ({self._unlogged} more since the last line)" if self._unlogged else ""
        self._logger.warning(
            "%s: rejected action #%d%s, the arms hold their last targets: %s",
            self._source,
            self.count,
            unlogged,
            error,
        )
        self._unlogged = 0


def _real_value(value, key: str) -> float:
    """``value`` as a float if it is one real number (module docstring); else raises
    `RejectedAction` naming ``key``. NaN and inf pass here (`_checked_vector` refuses them)."""
    if isinstance(value, bool | np.bool_):
        raise _not_a_number(value, key)
    if isinstance(value, numbers.Real):
        return _as_float(value, key)
    if isinstance(value, np.ndarray):
        return _one_element(value, value.size, value.dtype.kind in _REAL_DTYPE_KINDS, key)
    torch = _torch_of(value)
    if torch is not None:
        dtype = value.dtype
        real = dtype.is_floating_point or not (dtype.is_complex or dtype == torch.bool)
        return _one_element(value, value.numel(), real, key)
    raise _not_a_number(value, key)


def _values(values) -> np.ndarray:
    """Each of 14 values (`features.action_names` order) through `_real_value`; raises the
    first `RejectedAction`, listing the other bad keys."""
    names = features.action_names()
    vector = np.empty(len(names))
    errors = []
    for i, (name, value) in enumerate(zip(names, values, strict=True)):
        try:
            vector[i] = _real_value(value, name)
        except RejectedAction as exc:
            errors.append(exc)
    if errors:
        first = errors[0]
        also = _also(e.key for e in errors[1:])
        raise RejectedAction(first.key, first.problem, f"{first}{also}")
    return vector


def _checked_vector(vector: np.ndarray) -> np.ndarray:
    """``vector`` (14 floats in `features.action_names` order) if every value is finite
    and both quaternions are long enough to normalise; else raises `RejectedAction`
    naming the first non-finite key or the quaternion's arm."""
    names = features.action_names()
    bad = np.flatnonzero(~np.isfinite(vector))
    if bad.size:
        key = names[bad[0]]
        raise RejectedAction(
            key,
            "not finite",
            f"{key!r} is {vector[bad[0]]}{_also(names[i] for i in bad[1:])}: send a finite "
            f"{_unit(key)}",
        )
    for i, arm in enumerate(features.ARMS):
        quat = vector[7 * i + 3 : 7 * i + 7]
        try:
            as_unit_quaternion(quat, f"the {arm} quaternion ({arm}.qw … {arm}.qz)")
        except ValueError as exc:
            raise RejectedAction(
                f"{arm}.quaternion", "too short", f"{exc}; send a unit quaternion"
            ) from None
    return vector


def _torch_of(value):
    """The torch module if ``value`` is a torch tensor, else None (a tensor can only come
    from an imported torch, so nothing imports it here)."""
    torch = sys.modules.get("torch")
    return torch if torch is not None and isinstance(value, torch.Tensor) else None


def _one_element(value, size: int, real: bool, key: str) -> float:
    """The float of a numpy array or torch tensor holding one real number."""
    if size != 1:
        raise RejectedAction(
            key,
            "size",
            f"{key!r} is {_describe(value)}: send one number per key (a float, or an array "
            "of one element)",
        )
    if not real:
        raise _not_a_number(value, key)
    return _as_float(value.item(), key)


def _as_float(value, key: str) -> float:
    try:
        return float(value)
    except OverflowError:  # a Python int beyond float64
        raise RejectedAction(
            key,
            "too large",
            f"{key!r} is an int too large for a float ({reprlib.repr(value)}): send a {_unit(key)}",
        ) from None


def _not_a_number(value, key: str) -> RejectedAction:
    strings = " (strings are not parsed)" if isinstance(value, str | bytes) else ""
    return RejectedAction(
        key,
        "not a number",
        f"{key!r} is {_describe(value)}, not a number{strings}: send a {_unit(key)}",
    )


def _describe(value) -> str:
    """``None``, ``a str ('0.5')``, ``a numpy array of shape (2,) and dtype float64`` …"""
    if value is None:
        return "None"
    if isinstance(value, np.ndarray):
        return f"a numpy array of shape {value.shape} and dtype {value.dtype}"
    if _torch_of(value) is not None:
        return f"a torch tensor of shape {tuple(value.shape)} and dtype {value.dtype}"
    name = type(value).__name__
    article = "an" if name[:1].lower() in "aeiou" else "a"
    return f"{article} {name} ({reprlib.repr(value)})"


def _unit(key: str) -> str:
    """What the value of action name ``key`` is, e.g. ``float (m, the arm's base frame)``."""
    if key.rsplit(".", 1)[-1] in _POSITION_FIELDS:
        return "float (m, the arm's base frame)"
    return "float (a quaternion component, qw qx qy qz)"


def _also(keys) -> str:
    """`` (also bad: 'needle.x', 'needle.y')`` for the further bad keys, or nothing."""
    keys = list(keys)
    return f" (also bad: {', '.join(map(repr, keys))})" if keys else ""
