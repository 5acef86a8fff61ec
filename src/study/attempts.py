"""Every attempt of every seed, kept while it runs, so a lost machine loses no evaluation.

An **attempt** is one run directory's life: it starts from step 0 (a seed's first run, or
a run started over because its run directory went with its machine) and goes on through
every resume from its own checkpoints. It is known by its first start in the run's
``fingerprint.json``, which records when it started (:mod:`src.rl.records.fingerprint`):
a run directory with another first start is another attempt. A run that finds no
checkpoint in its own run directory (it stopped before its first) starts again there from
step 0, its evaluations.csv set aside first (src/rl/train.py): that is the same attempt
where the attempt has kept no evaluation yet, and the attempts table shows when it began
again; where it has (a config that evaluates before its first checkpoint), it is another
attempt, so that no row of the earlier one is replaced.

``<results_dir>/<study>/attempts/<variant>/seed<k>/``:

- ``attempt<N>.csv``: its evaluations in compare's per-run columns, every row that any
  snapshot saw (a step evaluated again after a resume takes the newer row);
- ``attempt<N>.fingerprint.json``: its run's ``fingerprint.json`` as last seen, every
  start (so the first tells the attempt), written before the CSV.

A **snapshot** copies each run directory of the study into its attempt:
``python -m src.cli sweep --config … --snapshot``, which
``scripts/commit_study_results.sh`` runs every 2 minutes before it commits, and the sweep
itself when a trial hands its results back (on a cluster, the only snapshot of a run on
another host's disk). Nothing under ``attempts/`` is named ``seed<k>.csv``, so
``compare`` over the study's folder never reads an attempt for a run.

Which attempt counts is the study's rule, the sweep YAML's ``attempts``:
``first_to_budget``, the first attempt (by N) that reached ``total_timesteps`` at the
study's code and CPU kind: its fingerprints among those of its variant's finished runs,
its CPU kinds among the study's (where they record any). An attempt that reached the
budget but was never handed back (its machine lost after its last evaluation) so still
counts, from its rows here, and is not trained again. ``summary.md`` lists every attempt.
"""

from __future__ import annotations

import csv
import io
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from src.rl.evaluations import EVALUATIONS_CSV
from src.rl.records.commits import describe_run_starts
from src.rl.records.run_fingerprints import (
    FINGERPRINT_FILE,
    RunFingerprints,
    fingerprint_path,
    kept_starts,
    read_fingerprints,
)
from src.study.curves import RUN_COLUMNS, _round, load_run, run_columns
from src.study.sweep_config import SweepConfig, Trial
from src.utils.io import atomic_path
from src.utils.report import format_table

ATTEMPTS_DIR = "attempts"
ATTEMPT_CSV = re.compile(r"attempt(\d+)\.csv")
FIRST_TO_BUDGET = "first_to_budget"


@dataclass
class Attempt:
    """One attempt as its files hold it: its number, its CSV, its rows (step order) and
    its run's ``fingerprint.json`` as last seen (None when there was none)."""

    number: int
    csv: Path
    rows: list[dict[str, float]]
    raw_fingerprints: dict[str, Any] | None

    @property
    def starts(self) -> list[dict[str, Any]]:
        """Its run's starts as last seen, kept or replaced."""
        return list((self.raw_fingerprints or {}).get("starts") or [])

    @property
    def first_start(self) -> dict[str, Any] | None:
        return self.starts[0] if self.starts else None

    @property
    def step(self) -> int:
        """The last evaluated step (0 before any evaluation)."""
        return int(self.rows[-1]["step"]) if self.rows else 0

    @property
    def fingerprints(self) -> RunFingerprints | None:
        """Its kept starts and their parts, as compare reads a run's."""
        return read_fingerprints(fingerprint_path(self.csv))

    def commit_line(self) -> str:
        """Its line of ``commit.txt``, from its kept starts."""
        recorded = self.raw_fingerprints or {}
        starts = kept_starts(list(recorded.get("starts") or []))
        line = describe_run_starts([(start["step"], start["commit"] or "?") for start in starts])
        return line or "unknown (the run did not record it)"


def attempts_directory(config: SweepConfig, variant: str, seed: int) -> Path:
    return Path(config.results_dir) / config.study / ATTEMPTS_DIR / variant / f"seed{seed}"


def read_attempts(directory: Path) -> list[Attempt]:
    """The attempts kept in ``directory``, by number."""
    from src.rl.evaluations import read_evaluations

    found = []
    for path in directory.glob("attempt*.csv") if directory.is_dir() else []:
        match = ATTEMPT_CSV.fullmatch(path.name)
        if match is None:
            continue
        fingerprints = fingerprint_path(path)
        raw = json.loads(fingerprints.read_text()) if fingerprints.is_file() else None
        rows = sorted(read_evaluations(path), key=lambda row: row["step"])
        found.append(Attempt(int(match.group(1)), path, rows, raw))
    return sorted(found, key=lambda attempt: attempt.number)


def _csv_text(rows: list[dict[str, float]]) -> str:
    """Rows as compare writes a per-run CSV (int steps, 6 significant digits)."""
    handle = io.StringIO()
    columns = run_columns(rows)
    writer = csv.DictWriter(handle, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow(
            {
                column: int(row["step"]) if column == "step" else _round(float(row[column]))
                for column in columns
            }
        )
    return handle.getvalue()


def rows_of_csv_text(text: str) -> list[dict[str, float]]:
    """The rows of a per-run CSV's text (a trial's handed-back ``csv``)."""
    rows = []
    for row in csv.DictReader(io.StringIO(text)):
        numbers = {key: float(value) for key, value in row.items()}
        numbers["step"] = int(numbers["step"])
        rows.append(numbers)
    return rows


def _write_if_changed(path: Path, text: str, suffix: str | None = None) -> bool:
    if path.is_file() and path.read_text() == text:
        return False
    with atomic_path(path, suffix=suffix) as tmp:
        tmp.write_text(text)
    return True


def record_attempt(
    directory: Path, rows: list[dict[str, float]], raw_fingerprints: dict[str, Any]
) -> Path:
    """Keep ``rows`` (a run's evaluations now) and its ``fingerprint.json`` in its
    attempt, a new one when it has none: the kept attempt with the run's first start that
    holds the start of the run's training now (its last start from step 0), else one with
    that first start and no evaluation yet. Rows kept before stay where the run no longer
    has them. Returns the attempt's CSV."""
    starts = raw_fingerprints.get("starts") or []
    if not starts:
        raise ValueError(f"{directory}: a fingerprint without starts names no attempt")
    life = _life_start(starts)
    attempts = read_attempts(directory)
    ours = [attempt for attempt in attempts if attempt.first_start == starts[0]]
    same = next((attempt for attempt in ours if life in attempt.starts), None)
    if same is None:  # a start from step 0 since: only an attempt with no row takes it in
        same = next((attempt for attempt in ours if not attempt.rows), None)
    number = same.number if same else max((a.number for a in attempts), default=0) + 1
    merged = {row["step"]: row for row in (same.rows if same else [])}
    merged.update({row["step"]: row for row in rows})
    path = directory / f"attempt{number}.csv"
    # The fingerprint first: a CSV is never kept without what names its attempt.
    fingerprints = json.dumps(raw_fingerprints, indent=1, sort_keys=True) + "\n"
    _write_if_changed(fingerprint_path(path), fingerprints)
    _write_if_changed(path, _csv_text([merged[step] for step in sorted(merged)]), ".csv")
    return path


def _life_start(starts: list[dict[str, Any]]) -> dict[str, Any]:
    """The start that the run's training now began with: its last from step 0 (its first
    where none is: a run that recorded starts only from a resume on)."""
    return next((start for start in reversed(starts) if start["step"] == 0), starts[0])


def run_rows(variant: str, seed: int, run_dir: Path) -> list[dict[str, float]]:
    """A run directory's evaluations now, with the training-rollout success from its
    events, in compare's per-run columns; [] before its first evaluation."""
    if not (run_dir / EVALUATIONS_CSV).is_file():
        return []
    run = load_run(variant, f"seed{seed}", run_dir / EVALUATIONS_CSV)
    if run is None:
        return []
    return [
        {column: run.evaluations[column][index] for column in RUN_COLUMNS}
        for index in range(len(run.steps))
    ]


def snapshot(config: SweepConfig, trials: list[Trial]) -> list[Path]:
    """Copy each trial's run directory, where it has started (its fingerprint.json), into
    its attempt; returns the attempts' CSVs."""
    written = []
    for trial in trials:
        recorded = trial.run_dir / FINGERPRINT_FILE
        if not recorded.is_file():
            continue
        raw = json.loads(recorded.read_text())
        rows = run_rows(trial.variant, trial.seed, trial.run_dir)
        directory = attempts_directory(config, trial.variant, trial.seed)
        written.append(record_attempt(directory, rows, raw))
    return written


def _reference(trials: list[Trial]) -> tuple[dict[str, set[str]], set[str]]:
    """The fingerprints of each variant's finished runs, and the CPU kinds of all the
    study's: what an attempt must match to count."""
    hashes: dict[str, set[str]] = {}
    kinds: set[str] = set()
    for trial in trials:
        if trial.status != "finished" or trial.source is None:
            continue
        recorded = read_fingerprints(fingerprint_path(trial.source))
        if recorded is None:
            continue
        hashes.setdefault(trial.variant, set()).update(recorded.hashes)
        kinds.update(kind for kind in recorded.cpu_kinds if kind is not None)
    return hashes, kinds


def disqualified(attempt: Attempt, hashes: set[str], kinds: set[str]) -> str | None:
    """Why ``attempt`` is not at the study's code and CPU kind, or None when it is."""
    recorded = attempt.fingerprints
    if recorded is None:
        return "it records no fingerprint"
    if hashes and not set(recorded.hashes) <= hashes:
        return f"fingerprint {recorded.describe()}, not its variant's {', '.join(sorted(hashes))}"
    own = {kind for kind in recorded.cpu_kinds if kind is not None}
    if kinds and not own <= kinds:
        return f"CPU kind {', '.join(sorted(own))}, not the study's {', '.join(sorted(kinds))}"
    return None


def count_finished_attempts(config: SweepConfig, trials: list[Trial]) -> None:
    """Mark finished each trial not finished otherwise whose first attempt to reach the
    budget at the study's code and CPU kind is kept (``first_to_budget``): its source is
    then that attempt's CSV. A trial another process trains now is left as it is."""
    hashes, kinds = _reference(trials)
    for trial in trials:
        if trial.status not in ("new", "resume"):
            continue
        attempts = read_attempts(attempts_directory(config, trial.variant, trial.seed))
        for attempt in attempts:
            if attempt.step < config.total_timesteps:
                continue
            if disqualified(attempt, hashes.get(trial.variant, set()), kinds) is None:
                trial.status, trial.step, trial.source = "finished", attempt.step, attempt.csv
            break  # first_to_budget: only the first to reach it can count


def handed_from_attempt(attempt: Attempt) -> dict[str, Any]:
    """What a trial would have handed back for the run of ``attempt``
    (:func:`src.study.results.run_results`), from its kept files alone."""
    from src.rl.records.run_fingerprints import fingerprints_text

    recorded = attempt.fingerprints
    return {
        "csv": attempt.csv.read_text(),
        "fingerprints": fingerprints_text(recorded) if recorded is not None else None,
        "raw_fingerprints": attempt.raw_fingerprints,
        "commit": attempt.commit_line(),
        "step": attempt.step,
    }


def attempts_table(config: SweepConfig, trials: list[Trial]) -> str:
    """``summary.md``'s list of every attempt of every seed: when it started, where, how
    far it got, and whether it is the run in the tables (and why not)."""
    hashes, kinds = _reference(trials)
    rows = []
    for trial in sorted(trials, key=lambda t: (t.variant, t.seed)):
        attempts = read_attempts(attempts_directory(config, trial.variant, trial.seed))
        in_tables = None
        if trial.status == "finished" and trial.source is not None:
            recorded = read_fingerprints(fingerprint_path(trial.source))
            first = recorded.starts[0] if recorded is not None else None
            # Its first kept start is one of its attempt's starts (the first, unless a
            # start from step 0 replaced it).
            in_tables = next((a for a in attempts if first in a.starts), None)
            if in_tables is None:
                rows.append(_committed_row(config, trial, recorded))
        counted_first = False
        for index, attempt in enumerate(attempts):
            reason = disqualified(attempt, hashes.get(trial.variant, set()), kinds)
            if attempt is in_tables:
                counted = "yes"
            elif attempt.step < config.total_timesteps:
                # Lost with its machine, stopped, or still training: the rows say which.
                counted = f"no: reached step {attempt.step} of {config.total_timesteps}"
            elif reason is not None:
                counted = f"no: {reason}"
            elif in_tables is not None:
                counted = f"no: attempt {in_tables.number} is the run in the tables"
            elif counted_first:
                counted = "no: an earlier attempt reached the budget first"
            else:
                counted = "not yet: reached the budget; the next sweep stores it"
            counted_first = counted_first or (
                attempt.step >= config.total_timesteps and reason is None
            )
            rows.append(_attempt_row(config, trial, attempt, attempts[:index], counted))
    if not rows:
        return ""
    table = format_table(rows, list(rows[0]))
    return (
        "## Attempts\n\nEvery attempt of every seed (`attempts/`; an attempt is one run "
        "directory's life, from step 0 through its resumes). The rule "
        f"(`attempts: {config.attempts}`): the first attempt to reach "
        f"{config.total_timesteps} steps at the study's code and CPU kind counts.\n\n"
        f"{table}\n"
    )


def _last(rows: list[dict[str, float]], metric: str) -> str:
    if not rows:
        return "none"
    return f"{rows[-1][metric]:.2f} at {int(rows[-1]['step'])}"


def _started(attempt: Attempt, earlier: list[Attempt]) -> str:
    """When ``attempt`` started, and when it started again from step 0 in its run
    directory (found no checkpoint there: its run had stopped before the first): its starts
    from step 0 that no ``earlier`` attempt holds."""
    held = [start for other in earlier for start in other.starts]
    own = [s for s in attempt.starts if s["step"] == 0 and s not in held] or attempt.starts[:1]
    if not own:
        return "unknown"
    text = own[0].get("started_at", "unknown")
    if len(own) > 1:
        again = ", ".join(start.get("started_at", "unknown") for start in own[1:])
        text += f" (again from step 0, before a first checkpoint, at {again})"
    return text


def _attempt_row(
    config: SweepConfig, trial: Trial, attempt: Attempt, earlier: list[Attempt], counted: str
) -> dict:
    recorded = attempt.fingerprints
    return {
        "variant": trial.variant,
        "seed": trial.seed,
        "attempt": attempt.number,
        "started (UTC)": _started(attempt, earlier),
        "CPU": recorded.describe_cpu() if recorded else "unknown",
        "steps reached": attempt.step,
        f"last {config.metric}": _last(attempt.rows, config.metric),
        "counted": counted,
    }


def _committed_row(config: SweepConfig, trial: Trial, recorded: RunFingerprints | None) -> dict:
    from src.rl.evaluations import read_evaluations

    rows = sorted(read_evaluations(trial.source), key=lambda row: row["step"])
    first = recorded.starts[0] if recorded is not None else {}
    return {
        "variant": trial.variant,
        "seed": trial.seed,
        "attempt": "not kept",
        "started (UTC)": first.get("started_at", "unknown"),
        "CPU": recorded.describe_cpu() if recorded else "unknown",
        "steps reached": int(rows[-1]["step"]) if rows else 0,
        f"last {config.metric}": _last(rows, config.metric),
        "counted": "yes (from before attempts were kept)",
    }
