"""Per-backend settings sections of a device config: only the selected backend's may be set.

`DaissFollowerConfig` nests ``--robot.sim.*`` and ``--robot.franka.*``, `DaissLeaderConfig`
``--teleop.ndi.*``, ``--teleop.sim.*`` and ``--teleop.replay.*``; a flag given to a backend
that is not selected would otherwise be silently ignored.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping


def changed_flags(section, default, flag: str) -> list[str]:
    """The flags (``flag.field``, nested configs field by field) whose value in ``section``
    differs from ``default``."""
    if not dataclasses.is_dataclass(section) or type(section) is not type(default):
        return [] if section == default else [flag]
    changed = []
    for f in dataclasses.fields(section):
        value, default_value = getattr(section, f.name), getattr(default, f.name)
        changed += changed_flags(value, default_value, f"{flag}.{f.name}")
    return changed


def check_unselected(device: str, backend: str, sections: Mapping[str, object]) -> None:
    """ValueError naming the flags set in the section of a backend other than ``backend``.

    ``device`` is the CLI prefix (``robot``, ``teleop``); ``sections`` maps each backend's
    name to its settings (a dataclass whose defaults mean "not set").
    """
    for name, section in sections.items():
        if name == backend:
            continue
        changed = changed_flags(section, type(section)(), f"--{device}.{name}")
        if changed:
            them = "them" if len(changed) > 1 else "it"
            raise ValueError(
                f"{', '.join(changed)} set for backend={name}, but --{device}.backend="
                f"{backend}: remove {them} or select --{device}.backend={name}"
            )
