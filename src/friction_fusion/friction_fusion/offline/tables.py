"""Per-drive Parquet tables of a run: one row per road measurement (``road``) and one per
vehicle-dynamics event (``events``), written as hive-partitioned datasets.

Layout under a tables root (``OUT/tables`` of ``offline -o OUT`` and of ``batch -o OUT``)::

    road/drive=NAME[/KEY=V...]/part-0.parquet
    events/drive=NAME[/KEY=V...]/part-0.parquet

``KEY=V`` are a batch sweep point's settings, one level per ``--sweep`` (values URI-escaped, as
hive partitioning reads them). pandas, dask.dataframe and DuckDB read ``road/`` or ``events/`` as
one table with ``drive`` (and the sweep keys) as columns. Every column's unit and meaning is in
its field metadata (``unit``, ``description``); the file's metadata holds the road type names,
seed and particle count. Files are written under a hidden name and renamed into place, so a
reader never sees half a file.
"""
from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path
from urllib.parse import quote

import numpy as np

PART = 'part-0.parquet'
KINDS = ('road', 'events')

# (name, arrow type, unit, description)
ROAD_COLUMNS = (
    ('stamp_ns', 'int64', 'ns', 'header stamp of the road measurement (every output carries it)'),
    ('drive_time_s', 'float64', 's', 'time since the first input message of the drive'),
    ('road_type', 'uint8', '', 'road type under the car (FrictionEstimate.road_type; 0: none known)'),
    ('road_type_name', 'string', '', "name of road_type ('none' for 0)"),
    ('road_type_probability', 'float64', '1', 'marginal posterior probability of road_type'),
    ('classified_type', 'uint8', '', 'argmax of the association marginal (/road/classification; 0: clutter)'),
    ('classified_probability', 'float64', '1', 'association marginal probability of classified_type'),
    ('smoothed_type', 'uint8', '', 'fixed-lag road type (/road/classification_smoothed)'),
    ('retrospective_type', 'uint8', '', "final best particle's road type (/road/classification_retrospective)"),
    ('mu', 'float64', '1', 'friction potential mu_max of the road under the car (mixture mean, eq. 17)'),
    ('mu_std', 'float64', '1', 'standard deviation of that mixture'),
    ('mu_lower_quantile', 'float64', '1', 'lower quantile of that mixture at quantile_level'),
    ('quantile_level', 'float64', '1', 'probability of mu_lower_quantile'),
    ('unknown_road', 'bool_', '',
     "the road under the car is unlike every known type (its mu is the conservative type's)"),
    ('synchronized', 'bool_', '', 'the fusion mirrored the classifier in step'),
    ('mu_measurements_fused', 'uint32', '', 'valid vehicle-dynamics mu fused since the start'),
    ('truth_road_type', 'uint8', '', 'true road type (/ground_truth/road; null without truth)'),
    ('truth_mu', 'float64', '1', 'true mu_max (null without truth)'),
    ('truth_clutter', 'bool_', '', 'the measurement is clutter (null without truth)'),
)
EVENT_COLUMNS = (
    ('stamp_ns', 'int64', 'ns', 'header stamp of the chassis sample that published the event'),
    ('drive_time_s', 'float64', 's', 'time since the first input message of the drive'),
    ('kind', 'string', '', "'valid_mu' (mu identified) or 'lower_bound' (an excitation proved mu >= mu_lower_bound)"),
    ('source', 'string', '', "'longitudinal' or 'lateral'"),
    ('mu', 'float64', '1', 'identified mu_max (null for a lower bound)'),
    ('mu_variance', 'float64', '1', 'variance of mu (null for a lower bound)'),
    ('mu_lower_bound', 'float64', '1',
     "mu_max >= this (the episode's utilisation less its noise margin; null for a valid mu)"),
    ('mu_lower_bound_variance', 'float64', '1', 'variance of the bound where the estimator gives one, else null'),
    ('excitation_start_ns', 'int64', 'ns', 'first chassis sample of the excitation behind the event'),
    ('excitation_end_ns', 'int64', 'ns', 'its last chassis sample'),
    ('driving_condition', 'uint8', '', 'TyreFrictionMeasurement.CONDITION_* of the sample'),
    ('driving_condition_name', 'string', '', 'name of driving_condition'),
    ('ground_speed_mps', 'float64', 'm/s', 'speed over ground from the non-driven wheels'),
)
SOURCES = ('longitudinal', 'lateral')


def partition(drive: str, point: tuple = ()) -> Path:
    """``drive=NAME[/KEY=V...]``: ``point`` as (key, value text) pairs, values URI-escaped."""
    path = Path(f'drive={quote(drive, safe="")}')
    for key, text in point:
        path = path / f'{key}={quote(str(text), safe="")}'
    return path


def remove_partition(root, part: Path) -> None:
    """Drop a drive's (partial) tables. The directories above it stay (another task may be writing
    into them): :func:`prune_empty` removes those left empty once no task runs."""
    for kind in KINDS:
        shutil.rmtree(Path(root) / kind / part, ignore_errors=True)


def prune_empty(root) -> None:
    """Remove the directories under ``root`` (a tables root) that hold no file, deepest first."""
    root = Path(root)
    if not root.is_dir():
        return
    for directory in sorted((p for p in root.rglob('*') if p.is_dir()), key=lambda p: len(p.parts), reverse=True):
        try:
            directory.rmdir()
        except OSError:
            pass                 # not empty


def _optional(value):
    """None for a missing or NaN number (a null cell), else the float."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


class DriveTables:
    """Collects one drive's rows while ``offline`` runs; :meth:`write` puts them on disk."""

    def __init__(self, first_stamp_ns: int | None = None):
        self.origin_ns = first_stamp_ns
        self.steps: list[tuple] = []         # (stamp, classified type, its probability) per road step
        self.estimates: list[dict] = []      # FrictionEstimate fields, in step order
        self.smoothed: dict[int, int] = {}   # step index -> fixed-lag type
        self.retrospective: list[int] = []
        self.truth: dict[int, dict] = {}     # stamp -> RoadTruth fields
        self.events: list[tuple] = []
        self.type_names: list[str] = []

    def add_step(self, stamp_ns: int, classification: dict) -> None:
        road_type = int(classification['road_type'])
        self.steps.append((int(stamp_ns), road_type, float(classification['probabilities'][road_type])))

    def add_tyre(self, output: dict) -> None:
        """A TyreFrictionMeasurement's fields: kept when it carries a valid mu or a lower bound."""
        if output.get('mu_valid'):
            kind = 'valid_mu'
            mu, variance, bound, bound_variance = output['mu'], output['mu_variance'], None, None
        elif output.get('mu_lower_bound_valid'):
            kind = 'lower_bound'
            mu = variance = None
            bound, bound_variance = output['mu_lower_bound'], output.get('mu_lower_bound_variance')
        else:
            return
        self.events.append((int(output['stamp_ns']), kind, SOURCES[int(output.get('source', 0))],
                            _optional(mu), _optional(variance), _optional(bound), _optional(bound_variance),
                            int(output.get('excitation_start_ns', 0)), int(output.get('excitation_end_ns', 0)),
                            int(output.get('driving_condition', 0)), _optional(output.get('ground_speed'))))

    def _drive_time(self, stamps: np.ndarray) -> np.ndarray:
        origin = self.origin_ns if self.origin_ns is not None else (int(stamps[0]) if stamps.size else 0)
        return (stamps - origin) * 1e-9

    def road_table(self, metadata: dict):
        import pyarrow as pa
        n = len(self.steps)
        estimates = self.estimates
        if len(estimates) != n or any(e['stamp_ns'] != s[0] for e, s in zip(estimates, self.steps)):
            raise RuntimeError('the fusion estimates are not one per road step in step order')
        stamps = np.array([s[0] for s in self.steps], dtype=np.int64)
        names = ['none', *self.type_names]
        road_type = [e['road_type'] for e in estimates]
        truths = [self.truth.get(int(s)) for s in stamps]
        retrospective = self.retrospective if len(self.retrospective) == n else [None] * n
        columns = {
            'stamp_ns': stamps, 'drive_time_s': self._drive_time(stamps),
            'road_type': road_type,
            'road_type_name': [names[t] if t < len(names) else f'type_{t}' for t in road_type],
            'road_type_probability': [e.get('road_type_probability') for e in estimates],
            'classified_type': [s[1] for s in self.steps],
            'classified_probability': [s[2] for s in self.steps],
            'smoothed_type': [self.smoothed.get(k) for k in range(n)],
            'retrospective_type': retrospective,
            'mu': [e['mu'] for e in estimates],
            'mu_std': np.sqrt([e['mu_variance'] for e in estimates]),
            'mu_lower_quantile': [e['mu_lower_quantile'] for e in estimates],
            'quantile_level': [e['quantile_level'] for e in estimates],
            'unknown_road': [bool(e.get('unknown_road', False)) for e in estimates],
            'synchronized': [e['synchronized'] for e in estimates],
            'mu_measurements_fused': [e['mu_measurements_fused'] for e in estimates],
            'truth_road_type': [None if t is None else int(t['road_type']) for t in truths],
            'truth_mu': [None if t is None else float(t['mu_max']) for t in truths],
            'truth_clutter': [None if t is None else bool(t['clutter']) for t in truths],
        }
        return _table(ROAD_COLUMNS, columns, metadata, pa)

    def events_table(self, metadata: dict):
        import pyarrow as pa
        from vehicle_dynamics_estimator.condition import CONDITION_NAMES
        rows = list(zip(*self.events)) if self.events else [[] for _ in range(11)]
        (stamp, kind, source, mu, variance, bound, bound_variance, start, end, condition, speed) = rows
        stamps = np.array(stamp, dtype=np.int64)
        columns = {
            'stamp_ns': stamps, 'drive_time_s': self._drive_time(stamps), 'kind': kind, 'source': source,
            'mu': mu, 'mu_variance': variance, 'mu_lower_bound': bound, 'mu_lower_bound_variance': bound_variance,
            'excitation_start_ns': start, 'excitation_end_ns': end, 'driving_condition': condition,
            'driving_condition_name': [CONDITION_NAMES.get(c, str(c)) for c in condition],
            'ground_speed_mps': speed,
        }
        return _table(EVENT_COLUMNS, columns, metadata, pa)

    def write(self, root, part: Path, metadata: dict) -> dict[str, int]:
        """Both tables into ``root/{road,events}/part``; rows written per table."""
        metadata = {**metadata, 'type_names': json.dumps(self.type_names)}
        written = {}
        for kind, table in (('road', self.road_table(metadata)), ('events', self.events_table(metadata))):
            write_parquet(table, Path(root) / kind / part / PART)
            written[kind] = table.num_rows
        return written


def _table(spec, columns: dict, metadata: dict, pa):
    fields = [pa.field(name, getattr(pa, kind)(), metadata={'unit': unit, 'description': text})
              for name, kind, unit, text in spec]
    schema = pa.schema(fields, metadata={k: str(v) for k, v in metadata.items()})
    return pa.Table.from_arrays([_arrow_array(pa, f.type, columns[f.name]) for f in fields], schema=schema)


def _arrow_array(pa, arrow_type, values):
    """An Arrow array of ``values`` (None: null) built from its buffers. (``pa.array`` would do,
    but its first call imports pandas, a second or more of an offline run that never uses it.)"""
    values = values.tolist() if isinstance(values, np.ndarray) else list(values)
    n = len(values)
    valid = np.fromiter((v is not None for v in values), dtype=bool, count=n)
    validity = None if valid.all() else pa.py_buffer(np.packbits(valid, bitorder='little'))
    nulls = n - int(np.count_nonzero(valid))
    if pa.types.is_string(arrow_type):
        encoded = [b'' if v is None else str(v).encode() for v in values]
        offsets = np.zeros(n + 1, dtype=np.int32)
        np.cumsum([len(b) for b in encoded], out=offsets[1:])
        buffers = [validity, pa.py_buffer(offsets), pa.py_buffer(b''.join(encoded))]
    elif pa.types.is_boolean(arrow_type):
        bits = np.fromiter((bool(v) for v in values), dtype=bool, count=n)
        buffers = [validity, pa.py_buffer(np.packbits(bits, bitorder='little'))]
    else:
        dtype = np.dtype(str(arrow_type))          # int64, uint8, uint32, double
        data = np.array([0 if v is None else v for v in values], dtype=dtype)
        buffers = [validity, pa.py_buffer(data)]
    return pa.Array.from_buffers(arrow_type, n, buffers, null_count=nulls)


def write_parquet(table, path: Path) -> None:
    """``table`` to ``path`` under a hidden name (readers skip it), then renamed into place."""
    import pyarrow.parquet as pq
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f'.{path.name}.tmp')
    pq.write_table(table, tmp, compression='zstd')
    os.replace(tmp, path)


def summary_table(rows: list[dict], names: list[str]):
    """``summary.csv``'s rows as an Arrow table: a column of numbers (None for empty cells) where
    every value is one, of text otherwise."""
    import pyarrow as pa
    arrays = []
    for name in names:
        values = [row.get(name) for row in rows]
        values = [None if isinstance(v, float) and not math.isfinite(v) else v for v in values]
        try:
            array = pa.array(values)
        except (pa.ArrowInvalid, pa.ArrowTypeError):
            array = pa.array([None if v is None else str(v) for v in values], type=pa.string())
        if pa.types.is_null(array.type):
            array = array.cast(pa.string())
        arrays.append(array)
    return pa.table(arrays, names=names)
