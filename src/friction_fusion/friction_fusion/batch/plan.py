"""The tasks of a batch run: drives x sweep points, their output layout, and what --resume skips.

Layout of OUT::

    OUT/NAME/                  output of drive NAME (the drive directory's name), no sweep: its
                               bag with ``--outputs bag``, and its completion marker
    OUT/NAME/KEY=V/[KEY=V/]    output of one sweep point (one level per --sweep)
    OUT/tables/road/drive=NAME/[KEY=V/]part-0.parquet     the road-step table of a task
    OUT/tables/events/drive=NAME/[KEY=V/]part-0.parquet   its vehicle-dynamics events
                               (``--outputs tables``, the default; friction_fusion.offline.tables)
    OUT/params/LABEL.yaml      the parameter file each task ran with (--params with the point's
                               node parameters set), so `offline DRIVE --params` reproduces a row
    OUT/summary.csv            one row per task, and the same in OUT/summary.parquet

Every finished output holds ``batch.json`` (:mod:`.task`), written last and atomically: an
output with it is complete (bag and tables), one without it is the remains of an interrupted task.
"""
from __future__ import annotations

import hashlib
import json
import tempfile
from dataclasses import dataclass
from pathlib import Path

from friction_io.cli import UserError

from .sweep import apply_point, point_label

RESERVED_NAMES = ('params', 'summary.csv', 'summary.parquet', 'tables')


@dataclass(frozen=True)
class Task:
    """One drive at one sweep point: everything a worker needs, small and picklable."""
    drive: str              # input bag
    name: str               # the drive directory's name
    point: tuple            # sweep.Setting values of this task ('' label without sweeps)
    output: str             # output bag directory
    params_file: str
    seed: int | None
    particles: int | None
    config: str             # digest of what the output depends on (resume checks it)
    outputs: str = 'tables'  # friction_fusion.offline.outputs spec
    tables: str = ''        # tables root (OUT/tables)

    @property
    def partition(self):
        """The task's partition of the tables: drive=NAME[/KEY=V...]."""
        from ..offline.tables import partition
        return partition(self.name, tuple((s.key, s.text) for s in self.point))

    @property
    def label(self) -> str:
        return point_label(self.point)


def drive_names(drives: list[str]) -> list[str]:
    """Output names of the drives; UserError if two share one or one is reserved."""
    names = [Path(d).resolve().name for d in drives]
    seen: dict[str, str] = {}
    for drive, name in zip(drives, names):
        if name in RESERVED_NAMES:
            raise UserError(f'drive {drive}: its name {name!r} is reserved in the output directory; rename it')
        if name in seen:
            raise UserError(f'drives {seen[name]} and {drive} have the same name {name!r}: '
                            f'their outputs would collide; give them distinct directory names')
        seen[name] = drive
    return names


def parameter_file_label(point: tuple) -> str:
    """Name of a point's parameter file: its node-parameter settings only (seed and particles
    are command-line options, not file content), 'default' without any."""
    node_settings = tuple(s for s in point if '.' in s.key)
    return point_label(node_settings) or 'default'


def config_digest(drive: str, document: dict, seed, particles, outputs: str) -> str:
    text = json.dumps({'drive': drive, 'params': document, 'seed': seed, 'particles': particles,
                       'outputs': outputs}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def check_cores(document: dict, seed, particles, what: str) -> None:
    """Build the cores as a task will, so a bad value is refused before anything starts."""
    import yaml

    from ..offline.pipeline import build_cores
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'params.yaml'
        path.write_text(yaml.safe_dump(document, sort_keys=False))
        try:
            build_cores(path if document else None, seed, particles)
        except UserError as exc:
            raise UserError(f'{what}: {exc}') from None


def make_plan(drives: list[str], out: Path, base_document: dict, points: list[tuple],
              seed: int | None, particles: int | None,
              outputs: str = 'tables') -> tuple[list[Task], dict[Path, dict]]:
    """(tasks, parameter documents to write by path); UserError for a bad point or name."""
    names = drive_names(drives)
    documents: dict[Path, dict] = {}
    settings = []
    for point in points:
        try:
            document, point_seed, point_particles = apply_point(base_document, point, seed, particles)
        except ValueError as exc:
            raise UserError(str(exc)) from None
        check_cores(document, point_seed, point_particles, f'sweep point {point_label(point)}' if point else 'parameters')
        path = out / 'params' / f'{parameter_file_label(point)}.yaml'
        documents[path] = document
        settings.append((point, document, path, point_seed, point_particles))
    tasks = []
    for drive, name in zip(drives, names):
        drive = str(Path(drive).resolve())
        for point, document, path, point_seed, point_particles in settings:
            output = out / name
            for setting in point:
                output = output / setting.label
            tasks.append(Task(drive, name, point, str(output), str(path), point_seed, point_particles,
                              config_digest(drive, document, point_seed, point_particles, outputs),
                              outputs, str(out / 'tables')))
    return tasks, documents
