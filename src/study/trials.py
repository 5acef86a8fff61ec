"""Running a study's trials: each an ``rl`` run, as a Ray Tune trial (:func:`run_on_ray`,
here or on a cluster) or as a process of its own here (:func:`run_serially`).

A Ray trial's worker imports this module to call :func:`run_trial`, and the run's
fingerprint hashes the learning modules loaded when training starts
(``src.rl.records.fingerprint.loaded_learning_sources``). So this module imports nothing
of the project at its top: a Ray trial then loads what ``python -m src.cli rl`` loads, and
both kinds of trial of one code record one fingerprint (``tests/test_sweep.py`` checks).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from collections.abc import Callable
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from src.study.sweep_config import SweepConfig, Trial

TRIAL_LOG = "rl.log"
# The key of a trial's reported result that carries its run's results (run_results).
RESULTS_KEY = "run_results"


def run_trial(config: dict) -> None:
    """One Tune trial: the ``rl`` command in the driver's working directory (Tune starts
    trials in their own log directory), so relative paths in overrides resolve as typed.
    Its output goes to ``rl.log`` in the run directory, not to the sweep's console, which
    would interleave every trial's training tables. It reports its run's results
    (:func:`src.study.results.run_results`) to Tune, which carries them to the driver
    from any host."""
    from ray import tune

    from src.rl.train import main as rl_main

    params = config["trial"]
    os.chdir(params["cwd"])
    run_dir = Path(params["run_dir"])
    run_dir.mkdir(parents=True, exist_ok=True)
    log = run_dir / TRIAL_LOG
    with log.open("a") as handle, redirect_stdout(handle), redirect_stderr(handle):
        code = rl_main(params["argv"])
    if code != 0:
        raise RuntimeError(f"rl exited with status {code}; its output is in {log}")
    # Imported after training: the fingerprint was recorded at its start.
    from src.study.results import run_results

    handed = run_results(run_dir)
    # One string: Tune's loggers flatten nested results and drop or split what is not a
    # number; a string reaches the driver as it was sent.
    tune.report({"env_steps": handed["step"], RESULTS_KEY: json.dumps(handed)})


def run_on_ray(
    trials: list[Trial],
    config: SweepConfig,
    address: str | None,
    on_trial_done: Callable[[str, dict[str, Any]], None] | None = None,
) -> dict[str, str]:
    """Run ``trials`` as Tune trials; returns the error of each failed one by name.
    ``on_trial_done(name, handed)`` is called in this process as each trial finishes,
    with the results it handed back (:func:`src.study.results.run_results`).
    ``ValueError`` before any trial starts when the cluster lacks a resource that each
    trial needs."""
    import ray
    from ray import tune

    if address is None:
        ray.init(address="local", num_cpus=os.cpu_count(), include_dashboard=False)
    else:
        ray.init(address=address)
    needed = {"CPU": config.cpus_per_trial, **config.resources_per_trial}
    available = ray.cluster_resources()
    # Tune would wait forever for a trial that no node can hold.
    lacking = [f"{key} {amount:g} (it has {available.get(key, 0):g})"
               for key, amount in needed.items() if available.get(key, 0) < amount]  # fmt: skip
    if lacking:
        ray.shutdown()
        raise ValueError(f"each trial needs what the Ray cluster lacks: {', '.join(lacking)}")
    by_name = {f"{trial.variant}_seed{trial.seed}": trial for trial in trials}
    params = [
        {"name": name, "argv": trial.argv, "run_dir": str(trial.run_dir), "cwd": os.getcwd()}
        for name, trial in by_name.items()
    ]
    storage = config.ray_storage
    if storage is not None and "://" not in storage:  # a URI (s3://…) goes to Tune as it is
        storage = str(Path(storage).expanduser().resolve())
    callbacks = []
    if on_trial_done is not None:

        class TrialDone(tune.Callback):
            """The sweep's hook after each trial, so a finished seed's results are on
            disk (to commit) while the rest of the sweep still runs."""

            def on_trial_complete(self, iteration, trials, trial, **info) -> None:
                handed = json.loads(trial.last_result[RESULTS_KEY])
                on_trial_done(trial.config["trial"]["name"], handed)

        callbacks.append(TrialDone())
    try:
        tuner = tune.Tuner(
            tune.with_resources(run_trial, needed),
            param_space={"trial": tune.grid_search(params)},
            tune_config=tune.TuneConfig(
                trial_name_creator=_trial_name,
                trial_dirname_creator=_trial_name,
                # A fresh worker process per trial: it imports the code as it is when the
                # trial starts (what its run records as its commit) and inherits no torch
                # thread count or module state from the trial before.
                reuse_actors=False,
            ),
            run_config=tune.RunConfig(
                name=config.study, storage_path=storage, verbose=1, callbacks=callbacks
            ),
        )
        results = tuner.fit()
    finally:
        ray.shutdown()
    # Ray's error carries the trial's whole traceback, which its log holds already.
    return {
        result.config["trial"]["name"]: str(result.error).strip().splitlines()[-1]
        for result in results
        if result.error is not None
    }


def rl_command(argv: list[str]) -> list[str]:
    """The ``rl`` command of a trial with options ``argv``, in this interpreter."""
    return [sys.executable, "-m", "src.cli", "rl", *argv]


def run_serially(
    trials: list[Trial], on_trial_done: Callable[[str, dict[str, Any]], None] | None = None
) -> dict[str, str]:
    """Run ``trials`` here, one after another, each as an ``rl`` process of its own (as a
    Tune trial gets a fresh worker: no torch thread count or module state carries over),
    its output appended to ``rl.log`` in its run directory; returns the error of each
    failed one by name, and calls ``on_trial_done`` as :func:`run_on_ray` does.

    Ctrl-C (or SIGINT to this process alone, which is passed on to the running trial)
    stops the trial where it is, to resume from its last checkpoint, and starts no other."""
    errors = {}
    # A driver started in the background (nohup … &) inherits SIGINT ignored, and so
    # would its trials: with a handler of its own here, kill -INT stops it, and each
    # trial starts with SIGINT's default (exec resets a handler, not an ignore).
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        for trial in trials:
            name = f"{trial.variant}_seed{trial.seed}"
            trial.run_dir.mkdir(parents=True, exist_ok=True)
            log = trial.run_dir / TRIAL_LOG
            with log.open("a") as handle:
                process = subprocess.Popen(rl_command(trial.argv), stdout=handle, stderr=handle)
                try:
                    code = process.wait()
                except KeyboardInterrupt:
                    # A terminal's Ctrl-C reached the trial too; a kill -INT of the
                    # driver did not.
                    try:
                        process.wait(timeout=2)
                    except subprocess.TimeoutExpired:
                        process.send_signal(signal.SIGINT)
                    process.wait()
                    print(f"stopped during {name}; the next sweep resumes it", file=sys.stderr)
                    return errors
            if code != 0:
                errors[name] = f"rl exited with status {code}; its output is in {log}"
            elif on_trial_done is not None:
                from src.study.results import run_results

                on_trial_done(name, run_results(trial.run_dir))
        return errors
    finally:
        signal.signal(signal.SIGINT, previous)


def _trial_name(trial) -> str:
    return trial.config["trial"]["name"]
