"""Reads a ``.rrd`` file back with Rerun's own reader (`rerun.chunk.RrdReader`)."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pyarrow as pa
from rerun.chunk import RrdReader


class RecordingContents:
    """The chunks of a file's recording, by entity, split into temporal and static data."""

    def __init__(self, path):
        reader = RrdReader(path)
        temporal, static = defaultdict(list), defaultdict(list)
        for chunk in reader.stream().to_chunks():
            tables = static if chunk.is_static else temporal
            tables[chunk.entity_path].append(pa.Table.from_batches([chunk.to_record_batch()]))
        self.temporal = {
            e: pa.concat_tables(t, promote_options="default") for e, t in temporal.items()
        }
        self.static = {e: pa.concat_tables(t, promote_options="default") for e, t in static.items()}
        self.blueprint_views = {}
        """View class by space origin, from the file's blueprint store."""
        for store in reader.blueprints():
            for chunk in reader.stream(store=store).to_chunks():
                columns = chunk.to_record_batch().to_pydict()
                if "ViewBlueprint:class_identifier" in columns:
                    origin = columns["ViewBlueprint:space_origin"][0][0]
                    self.blueprint_views[origin] = columns["ViewBlueprint:class_identifier"][0][0]

    def entities(self) -> set[str]:
        return set(self.temporal) | set(self.static)

    def frames(self, entity: str) -> np.ndarray:
        """The frame indices of ``entity``'s temporal rows, sorted."""
        return np.sort(self.temporal[f"/{entity}"].column("frame_index").to_numpy())

    def series(self, entity: str, component: str) -> tuple[np.ndarray, list]:
        """``(frame_index, values)`` of the rows of ``entity`` holding ``component``, in frame
        order; each value is the row's list of instances."""
        table = self.temporal[f"/{entity}"]
        frames = np.asarray(table.column("frame_index").to_pylist())
        values = table.column(component).to_pylist()
        keep = [i for i in np.argsort(frames, kind="stable") if values[i] is not None]
        return frames[keep], [values[i] for i in keep]

    def array(self, entity: str, component: str) -> tuple[np.ndarray, np.ndarray]:
        """`series` with the values stacked into one float array (frames, instances, ...)."""
        frames, values = self.series(entity, component)
        return frames, np.asarray(values, dtype=float)

    def timestamps(self, entity: str) -> np.ndarray:
        """The ``timestamp`` timeline (s) of ``entity``'s rows, in frame order."""
        table = self.temporal[f"/{entity}"]
        order = np.argsort(table.column("frame_index").to_pylist(), kind="stable")
        return table.column("timestamp").cast(pa.int64()).to_numpy()[order] * 1e-9

    def static_value(self, entity: str, component: str) -> list:
        return self.static[f"/{entity}"].column(component).drop_null().to_pylist()[0]
