"""A study's runs as TensorBoard event files: ``tensorboard --logdir <study>/tensorboard``
shows every run at once, without training any of them.

One TensorBoard run per training run, named ``<variant>/seed<k>``, made from its per-run
CSV (every evaluation): each column under the tag training logs it with
(``eval/success_rate``, ``rollout/success_rate``, ``eval/episode_length``, …), and the
run's variant and seed through TensorBoard's HParams plugin, so runs can be grouped and
filtered by variant against their success.

The same CSVs give the same bytes, so a study commits the files and a regenerated study
shows no change in git: an event's wall time is the run's training clock at that
evaluation (seconds since it started: TensorBoard's "relative" axis is training time),
each file has a fixed name, and the directory is replaced as a whole.
"""

from __future__ import annotations

import contextlib
import math
import shutil
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from unittest import mock

from src.utils.io import replace_directory

# The writer (torch.utils.tensorboard, and tensorboard's protobufs) is imported where it
# writes: this module's names (RunScalars, the folder and file names) are what compare,
# the sweep's planning and `compare --help` need, and torch alone takes seconds to import.

TENSORBOARD_DIR = "tensorboard"
# TensorBoard reads any file with "tfevents" in its name; the writer's own name carries
# the time, host and process id, which would make every export a new file.
EVENT_FILE = "events.out.tfevents.0.compare"


@dataclass(frozen=True)
class RunScalars:
    """What one run shows in TensorBoard."""

    name: str  # its path under the export: "<variant>/seed<k>"
    hparams: Mapping[str, str | int | float | bool]
    steps: Sequence[int]
    wall_clock_s: Sequence[float]  # the run's training clock at each step
    scalars: Mapping[str, Sequence[float]]  # tag → its value at each step; NaN: none logged


def write_tensorboard(runs: Sequence[RunScalars], directory: Path) -> list[Path]:
    """``runs`` as event files under ``directory``, which is replaced as a whole: written
    beside it first, so a reader never sees a half-written export. Returns the files."""
    directory = Path(directory)
    directory.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(
        tempfile.mkdtemp(prefix=f".{directory.name}.", suffix=".new", dir=directory.parent)
    )
    try:
        # Inside mkdtemp's private folder, made as a plain mkdir makes it (the umask's mode).
        staged = staging / directory.name
        staged.mkdir()
        domains = _hparam_domains(runs)
        for run in runs:
            _write_run(run, staged / run.name, domains)
        replace_directory(staged, directory)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return [directory / run.name / EVENT_FILE for run in runs]


def _hparam_domains(runs: Sequence[RunScalars]) -> dict[str, list]:
    """Every value each hparam takes in the study, sorted: the HParams view offers them
    as a filter (show these variants only)."""
    domains: dict[str, set] = {}
    for run in runs:
        for key, value in run.hparams.items():
            domains.setdefault(key, set()).add(value)
    return {key: sorted(values) for key, values in domains.items()}


def _write_run(run: RunScalars, run_dir: Path, domains: Mapping[str, list]) -> None:
    from torch.utils.tensorboard import SummaryWriter

    start, end = _wall_time(run.wall_clock_s[0]), _wall_time(run.wall_clock_s[-1])
    with _writer_clock(start):
        writer = SummaryWriter(str(run_dir))
    try:
        experiment, session_start, session_end = _hparams_summaries(run, domains)
        writer.file_writer.add_summary(experiment, walltime=start)
        writer.file_writer.add_summary(session_start, walltime=start)
        for index, step in enumerate(run.steps):
            for tag, values in run.scalars.items():
                if math.isfinite(values[index]):
                    wall_time = _wall_time(run.wall_clock_s[index])
                    writer.add_scalar(tag, float(values[index]), int(step), walltime=wall_time)
        writer.file_writer.add_summary(session_end, walltime=end)
    finally:
        writer.close()
    (written,) = run_dir.glob("events.out.tfevents.*")
    written.rename(run_dir / EVENT_FILE)


def _hparams_summaries(run: RunScalars, domains: Mapping[str, list]):
    """torch's HParams summaries (experiment, session start, session end) of the run,
    with every scalar tag as a metric: the HParams view shows each one's last value (the
    zeros only name them, as in SB3's ``HParam``)."""
    from tensorboard.plugins.hparams.plugin_data_pb2 import HParamsPluginData
    from torch.utils.tensorboard.summary import hparams

    experiment, session_start, session_end = hparams(
        dict(run.hparams),
        {tag: 0.0 for tag in run.scalars},
        {key: domains[key] for key in run.hparams},
    )
    # The hparams are a protobuf map, which protobuf serializes in hash order, and the
    # hash is seeded per process: serialized again in key order, the bytes are the same
    # in every process.
    for summary in (experiment, session_start):
        plugin_data = summary.value[0].metadata.plugin_data
        content = HParamsPluginData.FromString(plugin_data.content)
        plugin_data.content = content.SerializeToString(deterministic=True)
    return experiment, session_start, session_end


def _wall_time(seconds: float) -> float:
    return float(seconds) if math.isfinite(seconds) else 0.0


@contextlib.contextmanager
def _writer_clock(wall_time: float) -> Iterator[None]:
    """Make the event file writer, while it is built, stamp its first event (the file
    version) with ``wall_time`` instead of the time now: it takes no time to use, and
    that stamp alone would make every export's bytes differ. Only the writer module's
    name ``time`` is replaced, not the ``time`` module."""
    from tensorboard.summary.writer import event_file_writer

    with mock.patch.object(event_file_writer, "time", SimpleNamespace(time=lambda: wall_time)):
        yield
