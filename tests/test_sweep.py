"""``sweep``: planning, skipping finished runs, resuming interrupted ones, on Ray Tune."""

from __future__ import annotations

import contextlib
import csv
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
import yaml

from src.rl.evaluations import EVALUATIONS_CSV, read_evaluations
from src.rl.runs.lock import run_directory_holder
from src.rl.train import main as rl_main
from src.study import results as study_results
from src.study import sweep, trials
from src.study.compare import RUN_CSV_COLUMNS

REPO = Path(__file__).resolve().parents[1]
SMOKE = REPO / "configs" / "sweeps" / "smoke.yaml"


def _sweep_args(tmp_path: Path, *extra: str) -> list[str]:
    return [
        "--config", str(SMOKE),
        "--output_root", str(tmp_path / "runs"),
        "--results_dir", str(tmp_path / "results"),
        "--ray_storage", str(tmp_path / "ray"),
        *extra,
    ]  # fmt: skip


def _smoke_rl_args(tmp_path: Path, seed: int, total: int) -> list[str]:
    """What the smoke sweep runs for a seed, as a plain rl command."""
    smoke = yaml.safe_load(SMOKE.read_text())
    args = ["--config", str(REPO / smoke["variants"][0]["config"]), "--seed", str(seed)]
    for key, value in smoke["overrides"].items():
        args += sweep._option(key, value)  # exactly as the sweep passes them
    run_dir = tmp_path / "runs" / "ppo_state" / f"seed{seed}"
    return [*args, "--total_timesteps", str(total), "--output_dir", str(run_dir),
            "--progress_bar", "false"]  # fmt: skip


def _config(tmp_path: Path, *extra: str) -> sweep.SweepConfig:
    return sweep.parse(_sweep_args(tmp_path, *extra))[0]


def _checkpoint_step(run_dir: Path) -> int:
    return json.loads((run_dir / "checkpoints" / "latest.json").read_text())["step"]


def test_plan_gives_each_trial_its_rl_command_and_what_it_owes(tmp_path):
    trials = sweep.plan(_config(tmp_path))
    assert [(t.variant, t.seed, t.status) for t in trials] == [
        ("ppo_state", 0, "new"),
        ("ppo_state", 1, "new"),
    ]
    argv = trials[1].argv
    assert argv[argv.index("--output_dir") + 1] == str(tmp_path / "runs" / "ppo_state" / "seed1")
    assert argv[argv.index("--resume") + 1] == "false"  # nothing to resume yet
    assert argv[argv.index("--ppo.n_steps") + 1] == "16"

    for seed, step in ((0, 32), (1, 16)):
        directory = tmp_path / "runs" / "ppo_state" / f"seed{seed}" / "checkpoints"
        directory.mkdir(parents=True)
        (directory / "latest.json").write_text(json.dumps({"step": step, "model": "m.zip"}))
    statuses = [(t.status, t.step) for t in sweep.plan(_config(tmp_path))]
    assert statuses == [("finished", 32), ("resume", 16)]
    assert [t.status for t in sweep.plan(_config(tmp_path, "--total_timesteps", "16"))] == [
        "finished",
        "finished",
    ]


def test_an_overrides_string_reaches_the_rl_config_as_the_string_its_yaml_wrote(tmp_path):
    # A string the sweep YAML quotes ("1e-4", "32") stays a string: a str key (device)
    # gets it as written, not the float 0.0001 written back as "0.0001". Unquoted, 1e-4
    # is a float; a float key reads a quoted number as its number.
    sweep_yaml = tmp_path / "sweep.yaml"
    extra = '  device: "1e-4"\n  variant: "32"\n  ppo.learning_rate: "3e-4"\n'
    extra += "  ppo.gamma: 1e-2\n"
    smoke = SMOKE.read_text()
    assert smoke.count("\noverrides:\n") == 1
    sweep_yaml.write_text(smoke.replace("\noverrides:\n", "\noverrides:\n" + extra))
    config, dumped, _ = sweep.parse(["--config", str(sweep_yaml)])
    overrides = {
        "device": "1e-4",
        "variant": "32",
        "ppo.learning_rate": "3e-4",
        "ppo.gamma": 0.01,
    }
    assert {key: config.overrides[key] for key in overrides} == overrides
    # sweep.yaml, which replicate reads back, holds the same values.
    again = sweep_yaml.with_name("dumped.yaml")
    again.write_text(dumped)
    assert sweep.parse(["--config", str(again)])[0].overrides == config.overrides

    argv, variant = sweep.trial_options(config, config.variants[0], 0)
    rl_config = sweep.parse_config(argv)[0]
    assert (variant, rl_config.variant, rl_config.device) == ("32", "32", "1e-4")
    assert rl_config.ppo.learning_rate == 3e-4 and rl_config.ppo.gamma == 0.01
    assert rl_config.env.vec_env == "dummy"


def test_plan_runs_stage_by_stage_and_every_variants_first_seed_before_any_second(tmp_path):
    # A sweep cut short must leave as many seeds of each variant of a stage, not all of
    # the first; and no trial of a later stage before every one of an earlier stage.
    variants = json.dumps(
        [
            {"config": str(REPO / "configs/rl/ppo_state.yaml"), "seeds": [0, 1, 2]},
            {"config": str(REPO / "configs/rl/sac_state.yaml"), "seeds": [0], "stage": 1},
            {"config": str(REPO / "configs/rl/ppo_image.yaml"), "seeds": [5, 6]},
        ]
    )
    trials = sweep.plan(_config(tmp_path, "--variants", variants))
    assert [(t.variant, t.seed) for t in trials] == [
        ("ppo_state", 0),
        ("ppo_image", 5),
        ("ppo_state", 1),
        ("ppo_image", 6),
        ("ppo_state", 2),
        ("sac_state", 0),
    ]


@pytest.mark.parametrize(
    "extra,message",
    [
        (["--overrides", '{"ppo.n_step": 16}'], "n_step"),
        (["--overrides", '{"seed": 3}'], "seed is set by the sweep"),
        (["--cpus_per_trail", "2"], "cpus_per_trail"),
        (["--cpus_per_trial", "1000"], "cpus_per_trial must be in"),
        (["--resources_per_trial", '{"dreamer_test": 1}'], "resources_per_trial needs --address"),
        (["--metric", "success"], "metric 'success': expected one of"),
        # A success rate's 0.9 is no number of tasks: refused before training, not after.
        (["--metric", "sparse_return"], "metric sparse_return needs threshold: a number"),
        (["--threshold", "4"], "threshold 4: a success rate, in (0, 1]"),
        (["--total_timesteps", "-5"], "total_timesteps must be ≥ 1, got -5"),
        (["--variants", "[]"], "variants is empty"),
        (
            ["--variants", '[{"config": "configs/rl/ppo_state.yaml", "seeds": []}]'],
            "configs/rl/ppo_state.yaml: its seeds are empty",
        ),
        (["--status", "--total_timesteps", "0"], "total_timesteps must be ≥ 1, got 0"),
        (
            ["--resources_per_trial", '{"CPU": 1}', "--address", "127.0.0.1:1"],
            "custom resources only",
        ),
    ],
)
def test_a_bad_key_fails_before_ray_starts(extra, message, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(sweep, "run_on_ray", lambda *_: pytest.fail("Ray started"))
    assert sweep.main(_sweep_args(tmp_path, *extra)) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()


def test_a_cluster_without_the_resources_a_trial_needs_is_refused(tmp_path, monkeypatch, capsys):
    import ray

    monkeypatch.setattr(ray, "init", lambda **_: None)
    monkeypatch.setattr(ray, "shutdown", lambda: None)
    monkeypatch.setattr(ray, "cluster_resources", lambda: {"CPU": 4.0, "dreamer_test": 1.0})
    args = _sweep_args(tmp_path, "--address", "127.0.0.1:1")
    assert sweep.main([*args, "--resources_per_trial", '{"dreamer_test": 2, "gpu_host": 1}']) == 2
    error = capsys.readouterr().err
    assert "lacks: dreamer_test 2 (it has 1), gpu_host 1 (it has 0)" in error
    assert sweep.main([*args, "--cpus_per_trial", "8"]) == 2
    assert "lacks: CPU 8 (it has 4)" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()


def test_status_prints_where_each_trial_stands_and_runs_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(sweep, "run_on_ray", lambda *_: pytest.fail("Ray started"))
    directory = tmp_path / "runs" / "ppo_state" / "seed0" / "checkpoints"
    directory.mkdir(parents=True)
    (directory / "latest.json").write_text(json.dumps({"step": 16, "model": "m.zip"}))
    before = sorted(tmp_path.rglob("*"))

    assert sweep.main(_sweep_args(tmp_path, "--status")) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if "| ppo_state" in line]
    assert [row.split("|")[3:5] for row in rows] == [
        [" resume ", " 16/32     "],
        [" new    ", " 0/32      "],
    ]
    assert sorted(tmp_path.rglob("*")) == before  # no results, no run directory, no Ray


def test_rerun_skips_finished_runs_and_writes_the_results(tmp_path, monkeypatch, capsys):
    for seed in (0, 1):
        assert rl_main(_smoke_rl_args(tmp_path, seed, 32)) == 0
    checkpoints = tmp_path / "runs" / "ppo_state" / "seed0" / "checkpoints"
    before = {path.name: path.stat().st_mtime_ns for path in checkpoints.iterdir()}
    monkeypatch.setattr(sweep, "run_on_ray", lambda *_: pytest.fail("Ray started"))

    assert sweep.main(_sweep_args(tmp_path)) == 0
    assert {path.name: path.stat().st_mtime_ns for path in checkpoints.iterdir()} == before
    assert "| ppo_state | 0    | finished |" in capsys.readouterr().out
    results = tmp_path / "results" / "smoke"
    with (results / "summary.csv").open() as handle:
        (row,) = csv.DictReader(handle)
    assert (row["variant"], row["seeds"]) == ("ppo_state", "2")
    assert "steps_to_threshold_iqm" in row and "p_improvement_vs_ppo_state" in row
    for seed in (0, 1):
        committed = results / "runs" / "ppo_state" / f"seed{seed}.csv"
        rows = read_evaluations(committed)
        assert [r["step"] for r in rows] == [16, 32]
        assert all(0 <= r["rollout_success_rate"] <= 1 for r in rows)  # from the events
    # The same runs by their training-rollout success, beside the evaluations' figures.
    with (results / "rollout_success_rate" / "summary.csv").open() as handle:
        (rollout_row,) = csv.DictReader(handle)
    assert (rollout_row["variant"], rollout_row["seeds"]) == ("ppo_state", "2")
    assert not (results / "rollout_success_rate" / "runs").exists()
    assert yaml.safe_load((results / "sweep.yaml").read_text())["study"] == "smoke"
    # Each run's commit, as the run recorded it when it started.
    lines = (results / "commit.txt").read_text().splitlines()
    assert [line.split()[0] for line in lines] == ["ppo_state/seed0", "ppo_state/seed1"]
    assert all(len(line.split()[1]) == 40 for line in lines)

    # A sweep killed while compare writes (a session's end) has named the commits first.

    import src.study.compare

    def killed(*args, **kwargs):
        raise KeyboardInterrupt

    shutil.rmtree(results)
    monkeypatch.setattr(src.study.compare, "compare", killed)
    with pytest.raises(KeyboardInterrupt):
        sweep.main(_sweep_args(tmp_path))
    assert (results / "commit.txt").read_text().splitlines() == lines


def test_a_run_committed_as_csv_counts_as_finished_on_a_machine_without_it(
    tmp_path, monkeypatch, capsys
):
    # Session 1 finished both seeds and committed results/; session 2, on a new machine,
    # has the results but no runs/: nothing is retrained, and compare still sees both.
    for seed in (0, 1):
        assert rl_main(_smoke_rl_args(tmp_path, seed, 32)) == 0
    monkeypatch.setattr(sweep, "run_on_ray", lambda *_: pytest.fail("Ray started"))
    assert sweep.main(_sweep_args(tmp_path)) == 0

    shutil.rmtree(tmp_path / "runs")
    results = tmp_path / "results" / "smoke"
    commits = (results / "commit.txt").read_text()
    trials = sweep.plan(_config(tmp_path))
    assert [(t.status, t.step) for t in trials] == [("finished", 32), ("finished", 32)]
    assert trials[0].source == results / "runs" / "ppo_state" / "seed0.csv"
    assert sweep.main(_sweep_args(tmp_path)) == 0
    for name in ("summary.csv", "rollout_success_rate/summary.csv"):
        with (results / name).open() as handle:
            (row,) = csv.DictReader(handle)
        assert row["seeds"] == "2", name
    assert (results / "commit.txt").read_text() == commits
    # A committed run that stopped short is trained again from the start.
    short = _config(tmp_path, "--total_timesteps", "48")
    assert [t.status for t in sweep.plan(short)] == ["new", "new"]
    # One whose CSV lost its rows is damaged: refused, not held back and trained over.
    damaged = results / "runs" / "ppo_state" / "seed0.csv"
    damaged.write_text(damaged.read_text().splitlines()[0] + "\n")
    with pytest.raises(ValueError, match="seed0.csv is a per-run CSV with no evaluation rows"):
        sweep.plan(_config(tmp_path))


def test_a_sparse_return_headline_compares_the_success_rates_beside_it(
    tmp_path, monkeypatch, capsys
):
    # The four-task study's setting: tasks completed per episode in results/<study>/, its
    # threshold a number of tasks; both success rates in folders of their own, at 0.9.
    for seed in (0, 1):
        assert rl_main(_smoke_rl_args(tmp_path, seed, 32)) == 0
    monkeypatch.setattr(sweep, "run_on_ray", lambda *_: pytest.fail("Ray started"))
    extra = ("--metric", "sparse_return", "--threshold", "4")
    assert sweep.main(_sweep_args(tmp_path, *extra)) == 0
    results = tmp_path / "results" / "smoke"
    assert "sparse return" in (results / "summary.md").read_text()
    for metric in ("success_rate", "rollout_success_rate"):
        with (results / metric / "summary.csv").open() as handle:
            (row,) = csv.DictReader(handle)
        assert row["seeds"] == "2", metric
        assert "success" in (results / metric / "summary.md").read_text()


def test_a_seed_is_held_back_from_the_tables_until_every_variant_of_its_stage_has_it(
    tmp_path, capsys
):
    # The four-task study's order: a cheap baseline finishes its seeds first. Compared as
    # they finish, it would enter the tables with more seeds than the dreaming variants.
    variants = [
        {"config": str(REPO / "configs/rl/ppo_state.yaml"), "seeds": [0, 1]},
        {"config": str(REPO / "configs/rl/ppo_image.yaml"), "seeds": [0, 1]},
        {"config": str(REPO / "configs/rl/ppo_state.yaml"), "seeds": [2], "stage": 1},
    ]
    config = _config(tmp_path, "--variants", json.dumps(variants))
    results = tmp_path / "results" / "smoke"

    def finish(variant: str, seed: int, success: float) -> None:
        # A run as its trial hands it back: the per-run CSV, every evaluation to the end.
        path = sweep.committed_run_csv(config, variant, seed)
        path.parent.mkdir(parents=True, exist_ok=True)
        rows = ["16,0.0,0.0,8,1.0,0.0", f"32,{success},{success},8,2.0,{success}"]
        path.write_text("\n".join([",".join(RUN_CSV_COLUMNS), *rows]) + "\n")

    def seeds(name: str = "summary.csv") -> dict[str, str]:
        with (results / name).open() as handle:
            return {row["variant"]: row["seeds"] for row in csv.DictReader(handle)}

    finish("ppo_state", 0, 1.0)
    finish("ppo_state", 1, 0.0)
    written = sweep.write_results(sweep.plan(config), config, "study: smoke\n")
    assert written == [results / "sweep.yaml", results / "commit.txt"]
    assert not (results / "summary.md").exists()
    assert "no comparison yet" in capsys.readouterr().err

    finish("ppo_image", 0, 0.5)
    finish("ppo_state", 2, 1.0)  # stage 1's seed: the stage's only variant has it
    trials = sweep.plan(config)
    assert [f"{t.variant}/seed{t.seed}" for t in sweep.held_back(trials, 32)] == ["ppo_state/seed1"]
    sweep.write_results(trials, config, "study: smoke\n")
    assert seeds() == {"ppo_state": "2", "ppo_image": "1"}
    capsys.readouterr()
    assert sweep.main(_sweep_args(tmp_path, "--variants", json.dumps(variants), "--status")) == 0
    table = [line for line in capsys.readouterr().out.splitlines() if line.startswith("|")]
    cells = [line.split("|") for line in table]
    in_tables = {f"{row[1].strip()}/{row[2].strip()}": row[5].strip() for row in cells[2:]}
    assert in_tables == {
        "ppo_state/0": "yes", "ppo_image/0": "yes", "ppo_state/1": "waits", "ppo_image/1": "",
        "ppo_state/2": "yes",
    }  # fmt: skip
    assert seeds("rollout_success_rate/summary.csv") == {"ppo_state": "2", "ppo_image": "1"}
    with (results / "summary.csv").open() as handle:
        auc = {row["variant"]: float(row["auc_mean"]) for row in csv.DictReader(handle)}
    assert auc["ppo_state"] == pytest.approx(0.5)  # seeds 0 and 2: (0 + 1) / 2 each
    note = "held back from this comparison so that its variants are compared over the same"
    assert note in (results / "summary.md").read_text()
    assert "ppo_state/seed1" in (results / "summary.md").read_text()
    assert "seed1" not in (results / "per_run.md").read_text()
    # Held back from the tables only: its CSV stays, and TensorBoard shows it.
    assert read_evaluations(results / "runs" / "ppo_state" / "seed1.csv")[-1]["step"] == 32
    boards = {path.parent.relative_to(results / "tensorboard") for path in
              (results / "tensorboard").rglob("events.out.tfevents.*")}  # fmt: skip
    assert Path("ppo_state/seed1") in boards and len(boards) == 4

    finish("ppo_image", 1, 0.5)
    sweep.write_results(sweep.plan(config), config, "study: smoke\n")
    assert seeds() == {"ppo_state": "3", "ppo_image": "2"}
    assert "held back" not in (results / "summary.md").read_text()


def test_results_are_what_the_trials_hand_back_not_what_output_root_holds(
    tmp_path, monkeypatch, capsys
):
    # As on a cluster with no shared filesystem: the trials trained on another host's
    # disk, and the driver's output_root never holds them.
    elsewhere = tmp_path / "worker"
    for seed in (0, 1):
        assert rl_main(_smoke_rl_args(elsewhere, seed, 32)) == 0

    def ray(trials, config, address, on_trial_done):
        for trial in trials:
            run_dir = elsewhere / "runs" / trial.variant / f"seed{trial.seed}"
            # Through JSON, as Tune carries a reported result.
            handed = json.loads(json.dumps(study_results.run_results(run_dir)))
            on_trial_done(f"{trial.variant}_seed{trial.seed}", handed)
        return {}

    monkeypatch.setattr(sweep, "run_on_ray", ray)
    assert sweep.main(_sweep_args(tmp_path)) == 0
    assert not (tmp_path / "runs").exists()
    results = tmp_path / "results" / "smoke"
    with (results / "summary.csv").open() as handle:
        (row,) = csv.DictReader(handle)
    assert (row["variant"], row["seeds"]) == ("ppo_state", "2")
    for seed in (0, 1):
        trained = elsewhere / "runs" / "ppo_state" / f"seed{seed}"
        rows = read_evaluations(results / "runs" / "ppo_state" / f"seed{seed}.csv")
        expected = read_evaluations(trained / EVALUATIONS_CSV)
        assert [r["step"] for r in rows] == [r["step"] for r in expected] == [16, 32]
        assert [r["success_rate"] for r in rows] == [r["success_rate"] for r in expected]
        assert all(0 <= r["rollout_success_rate"] <= 1 for r in rows)  # from its events
        recorded = json.loads((trained / "fingerprint.json").read_text())
        stored = results / "runs" / "ppo_state" / f"seed{seed}.fingerprint.json"
        assert json.loads(stored.read_text())["fingerprints"] == recorded["fingerprints"]
    lines = (results / "commit.txt").read_text().splitlines()
    assert [line.split()[0] for line in lines] == ["ppo_state/seed0", "ppo_state/seed1"]
    assert all(len(line.split()[1]) == 40 for line in lines)

    # The same command again: both finished, from the results alone.
    monkeypatch.setattr(sweep, "run_on_ray", lambda *_: pytest.fail("Ray started"))
    assert sweep.main(_sweep_args(tmp_path)) == 0
    assert "| ppo_state | 1    | finished |" in capsys.readouterr().out


# On Ray, the sweep starts a local Ray cluster on every core: ≈ 25 s with both cores busy.
# Serial, it starts one rl process.
@pytest.mark.parametrize("runner", [pytest.param("ray", marks=pytest.mark.slow), "serial"])
def test_an_interrupted_trial_resumes_and_a_finished_one_is_skipped(runner, tmp_path, monkeypatch):
    assert rl_main(_smoke_rl_args(tmp_path, 0, 32)) == 0
    assert rl_main(_smoke_rl_args(tmp_path, 1, 16)) == 0  # as if stopped at its checkpoint
    finished = tmp_path / "runs" / "ppo_state" / "seed0"
    before = (finished / "checkpoints" / "latest.json").stat().st_mtime_ns
    if runner == "serial":
        monkeypatch.setattr(sweep, "run_on_ray", lambda *_: pytest.fail("Ray started"))
    else:
        # The local Ray's session in a temp dir of its own (short: its sockets live under
        # it), so that it does not re-point /tmp/ray/session_latest, which a study's sweep
        # running beside the tests reads.
        ray_tmp = Path(tempfile.mkdtemp(prefix="rt", dir="/tmp"))
        monkeypatch.setenv("RAY_TMPDIR", str(ray_tmp))

    try:
        assert sweep.main(_sweep_args(tmp_path, "--runner", runner)) == 0
    finally:
        if runner == "ray":
            shutil.rmtree(ray_tmp, ignore_errors=True)
    assert (finished / "checkpoints" / "latest.json").stat().st_mtime_ns == before
    resumed = tmp_path / "runs" / "ppo_state" / "seed1"
    assert _checkpoint_step(resumed) == 32
    assert [row["step"] for row in read_evaluations(resumed / EVALUATIONS_CSV)] == [16, 32]
    assert "resuming" in (resumed / sweep.TRIAL_LOG).read_text()
    assert (tmp_path / "results" / "smoke" / "learning_curves.png").is_file()
    # Ray Tune's own files stay in ray_storage, none among the runs.
    assert (tmp_path / "ray" / "smoke").is_dir() == (runner == "ray")
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == ["ppo_state"]


def test_a_serial_trial_that_fails_is_named_and_the_others_still_run(tmp_path, monkeypatch, capsys):
    ran = []

    def rl_command(argv):
        seed = int(argv[argv.index("--seed") + 1])
        ran.append(seed)
        return [sys.executable, "-c", f"import sys; print('seed {seed} ran'); sys.exit({3 - seed})"]

    monkeypatch.setattr(trials, "rl_command", rl_command)
    monkeypatch.setattr(study_results, "run_results", lambda _: pytest.fail("no run finished"))
    assert sweep.main(_sweep_args(tmp_path, "--runner", "serial")) == 1
    assert ran == [0, 1]
    err = capsys.readouterr().err
    for seed, code in ((0, 3), (1, 2)):
        log = tmp_path / "runs" / "ppo_state" / f"seed{seed}" / sweep.TRIAL_LOG
        assert f"error: trial ppo_state_seed{seed} failed: rl exited with status {code}" in err
        assert f"its output is in {log}" in err
        assert log.read_text() == f"seed {seed} ran\n"


def test_a_trial_that_another_process_trains_is_running_and_not_started(
    tmp_path, monkeypatch, capsys, hold_elsewhere
):
    """A trial whose run directory another process holds (a sweep started twice, an rl
    resumed by hand) is shown as running, with that process named, and is not started."""
    run_dir = tmp_path / "runs" / "ppo_state" / "seed0"
    run_dir.mkdir(parents=True)
    holder = hold_elsewhere(run_dir)
    assert sweep.main(_sweep_args(tmp_path, "--status")) == 0
    out, err = capsys.readouterr()
    rows = [line for line in out.splitlines() if "| ppo_state" in line]
    assert [row.split("|")[3] for row in rows] == [" running ", " new     "]
    note = f"note: ppo_state/seed0: another process trains in {run_dir} (pid {holder.pid} on host"
    assert note in err

    ran = []

    def rl_command(argv):
        ran.append(int(argv[argv.index("--seed") + 1]))
        return [sys.executable, "-c", "import sys; sys.exit(3)"]

    monkeypatch.setattr(trials, "rl_command", rl_command)
    assert sweep.main(_sweep_args(tmp_path, "--runner", "serial")) == 1
    assert ran == [1]
    out, err = capsys.readouterr()
    assert note in err and "| ppo_state | 0    | running |" in out
    assert not (run_dir / sweep.TRIAL_LOG).exists()  # its own process's log, untouched


def test_serial_and_a_ray_address_are_refused_together(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(sweep, "run_serially", lambda *_: pytest.fail("trials started"))
    args = _sweep_args(tmp_path, "--runner", "serial", "--address", "127.0.0.1:6379")
    assert sweep.main(args) == 2
    assert "--runner serial runs without Ray" in capsys.readouterr().err


# The sweep's driver in a process of its own (to kill), reporting on stderr every file it
# opens or lists under output_root (argv[1]) once Ray has started: nothing, when the
# trials' results reach it through Tune alone.
DRIVER = """
import os, sys
from src.study import sweep
output_root, armed = os.path.abspath(sys.argv[1]), []
def audit(event, args):
    if armed and event in ("open", "os.listdir", "os.scandir") and args:
        path = args[0]
        if isinstance(path, (str, bytes, os.PathLike)):
            path = os.path.abspath(os.fsdecode(path))
            if path == output_root or path.startswith(output_root + os.sep):
                print(f"driver read {path}", file=sys.stderr, flush=True)
sys.addaudithook(audit)
def run_on_ray(*args, run=sweep.run_on_ray):
    armed.append(True)
    return run(*args)
sweep.run_on_ray = run_on_ray
sys.exit(sweep.main(sys.argv[2:]))
"""


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _loopback() -> dict[str, str]:
    """The environment for a cluster and its drivers. Ray takes 127.0.0.1 for "this host"
    and swaps in the host's network address, unless told that it runs one node only: then
    they stay on loopback. Read at the call, not at import, so that what the conftest and
    the test set (the mesh cache, a monkeypatched variable) reaches them."""
    return {**os.environ, "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}


def _driver(tmp_path: Path, log: str, args: list[str]) -> subprocess.Popen:
    with (tmp_path / log).open("w") as handle:
        return subprocess.Popen(
            [sys.executable, "-c", DRIVER, str(tmp_path / "runs"), *args],
            cwd=REPO, env=_loopback(), stdout=handle, stderr=subprocess.STDOUT,
        )  # fmt: skip


def _stop_cluster(temp_dir: Path) -> None:
    """Stop the Ray cluster whose processes run under ``temp_dir``, and only it: ``ray
    stop`` stops every Ray on the host, a study's sweep running beside the tests too."""
    import psutil

    mine = [
        process
        for process in psutil.process_iter(["cmdline"])
        if any(str(temp_dir) in part for part in process.info["cmdline"] or [])
    ]
    for process in mine:
        with contextlib.suppress(psutil.NoSuchProcess):
            process.terminate()
    _, alive = psutil.wait_procs(mine, timeout=20)
    for process in alive:
        with contextlib.suppress(psutil.NoSuchProcess):
            process.kill()
    shutil.rmtree(temp_dir, ignore_errors=True)


# The slowest sweep test: a cluster's start and stop, and the two trials in turn (its one
# dreamer_test unit holds one at a time), each with a driver of its own.
@pytest.mark.slow
def test_a_sweep_on_a_real_ray_cluster_continues_after_its_driver_is_killed(tmp_path):
    ray = Path(sys.executable).with_name("ray")
    port = _free_port()
    address = f"127.0.0.1:{port}"
    # Its own temp dir, short (Ray's sockets live under it), by which _stop_cluster finds
    # this cluster's processes and no other's.
    temp_dir = Path(tempfile.mkdtemp(prefix="rt", dir="/tmp"))
    start = [
        str(ray), "start", "--head", "--port", str(port), "--node-ip-address", "127.0.0.1",
        "--temp-dir", str(temp_dir),
        "--num-cpus", "2", "--resources", json.dumps({"dreamer_test": 1}),
        "--ray-client-server-port", str(_free_port()),
        "--dashboard-agent-listen-port", str(_free_port()),
        "--include-dashboard", "false", "--disable-usage-stats",
    ]  # fmt: skip
    # Trials that the cluster alone can hold: the local Ray has no dreamer_test.
    args = [*_sweep_args(tmp_path), "--address", address,
            "--resources_per_trial", json.dumps({"dreamer_test": 1})]  # fmt: skip
    results = tmp_path / "results" / "smoke"
    first_csv = results / "runs" / "ppo_state" / "seed0.csv"
    drivers = []
    try:
        subprocess.run(
            start, cwd=REPO, env=_loopback(), check=True, capture_output=True, timeout=300
        )
        drivers.append(_driver(tmp_path, "first.log", args))
        # Killed as soon as the first trial has handed its results back.
        deadline = time.monotonic() + 300
        while not first_csv.is_file():
            assert drivers[0].poll() is None, (tmp_path / "first.log").read_text()
            assert time.monotonic() < deadline, (tmp_path / "first.log").read_text()
            time.sleep(0.2)
        drivers[0].kill()
        drivers[0].wait()
        # Ray ends the dead driver's trials (a trial's actor shares its owner's fate), and
        # with them their run directories' locks: until then, the next driver would find
        # the second trial running and leave it.
        second = tmp_path / "runs" / "ppo_state" / "seed1"
        deadline = time.monotonic() + 60
        while run_directory_holder(second) is not None:
            assert time.monotonic() < deadline, "the killed driver's trial still runs"
            time.sleep(0.2)
        finished = tmp_path / "runs" / "ppo_state" / "seed0" / "checkpoints" / "latest.json"
        before = finished.stat().st_mtime_ns

        drivers.append(_driver(tmp_path, "second.log", args))
        assert drivers[1].wait(timeout=300) == 0, (tmp_path / "second.log").read_text()
    finally:
        for driver in drivers:
            driver.kill()
        _stop_cluster(temp_dir)
    logs = [(tmp_path / name).read_text() for name in ("first.log", "second.log")]
    for log in logs:  # each joined the cluster, on loopback, and read no run directory
        assert f"Connecting to existing Ray cluster at address: {address}" in log
        assert "driver read" not in log
    assert "| ppo_state | 0    | finished |" in logs[1]  # skipped, not trained again
    assert finished.stat().st_mtime_ns == before
    with (results / "summary.csv").open() as handle:
        (row,) = csv.DictReader(handle)
    assert (row["variant"], row["seeds"]) == ("ppo_state", "2")
    for seed in (0, 1):
        rows = read_evaluations(results / "runs" / "ppo_state" / f"seed{seed}.csv")
        assert [r["step"] for r in rows] == [16, 32]
        assert (results / "runs" / "ppo_state" / f"seed{seed}.fingerprint.json").is_file()
    lines = (results / "commit.txt").read_text().splitlines()
    assert [line.split()[0] for line in lines] == ["ppo_state/seed0", "ppo_state/seed1"]


def test_a_trial_with_another_fingerprint_than_its_variants_finished_runs_is_refused(
    tmp_path, monkeypatch, capsys
):
    assert rl_main(_smoke_rl_args(tmp_path, 0, 32)) == 0
    assert rl_main(_smoke_rl_args(tmp_path, 1, 16)) == 0  # to resume
    started = []

    def ray(trials, *args):
        started.extend((t.variant, t.seed) for t in trials)
        return {}

    monkeypatch.setattr(sweep, "run_on_ray", ray)
    # The same code and config as the finished seed and its own start: seed1 resumes.
    assert sweep.main(_sweep_args(tmp_path)) == 0
    assert started == [("ppo_state", 1)]

    started.clear()
    smoke = yaml.safe_load(SMOKE.read_text())
    variants = [{"config": str(REPO / smoke["variants"][0]["config"]), "seeds": [0, 1],
                 "overrides": {"ppo.gamma": 0.98}}]  # fmt: skip
    mixed = _sweep_args(tmp_path, "--variants", json.dumps(variants))
    assert sweep.main(mixed) == 2
    error = capsys.readouterr().err
    assert "ppo_state/seed1 differs from seed0, seed1 (its own start) (fingerprint " in error
    assert "config (ppo.gamma 0.99 → 0.98)" in error and "--allow_mixed" in error
    assert started == []

    # Code changed since seed0 trained, and a library: both named. Its fingerprints as
    # the sweep stored them with its results, which it checks against from then on.
    path = tmp_path / "results" / "smoke" / "runs" / "ppo_state" / "seed0.fingerprint.json"
    recorded = json.loads(path.read_text())
    (parts,) = recorded["fingerprints"].values()
    parts["source"]["src/rl/train.py"] = "0" * 64
    parts["versions"]["torch"] = "1.0"
    path.write_text(json.dumps(recorded))
    assert sweep.main(_sweep_args(tmp_path)) == 2
    error = capsys.readouterr().err
    assert "source (src/rl/train.py changed)" in error and "versions (torch '1.0' → " in error

    assert sweep.main(_sweep_args(tmp_path, "--allow_mixed")) == 0
    assert "note: --allow_mixed: ppo_state/seed1 differs" in capsys.readouterr().err
    assert started == [("ppo_state", 1)]

    # A finished run from before fingerprints cannot be checked: a note, not a refusal.
    started.clear()
    path.unlink()
    assert sweep.main(_sweep_args(tmp_path)) == 0
    assert "ppo_state seed0 record no fingerprint" in capsys.readouterr().err
    assert started == [("ppo_state", 1)]


def _cpu(monkeypatch, *features: str) -> None:
    """This process's CPU kind, as the fingerprint reads it: an AMD EPYC with ``features``."""
    from src.rl.records import fingerprint
    from src.utils.cpu import CpuKind

    kind = CpuKind("AuthenticAMD", "AMD EPYC", features)
    monkeypatch.setattr(fingerprint, "read_cpu_kind", lambda: kind)


def _in_process(started: list[int]):
    """A run_on_ray that trains each trial here (on the CPU kind the test gives this
    process) and hands its results back as Tune would."""

    def ray(trials, config, address, on_trial_done):
        for trial in trials:
            started.append(trial.seed)
            assert rl_main(trial.argv) == 0
            handed = json.loads(json.dumps(study_results.run_results(trial.run_dir)))
            on_trial_done(f"{trial.variant}_seed{trial.seed}", handed)
        return {}

    return ray


def test_a_trial_on_another_cpu_kind_than_the_studys_finished_runs_is_refused(
    tmp_path, monkeypatch, capsys
):
    # Seed 0 finished on an AVX2-only machine; the next machine has AVX-512 as well. The
    # same seed and code can train another run there (docs/design.md, "CPUs differ").
    _cpu(monkeypatch, "avx2")
    assert rl_main(_smoke_rl_args(tmp_path, 0, 32)) == 0
    started: list[int] = []
    monkeypatch.setattr(sweep, "run_on_ray", _in_process(started))
    _cpu(monkeypatch, "avx2", "avx512f")
    capsys.readouterr()
    assert sweep.main(_sweep_args(tmp_path)) == 2
    error = capsys.readouterr().err
    assert (
        "trials would mix CPU kinds within the study:\n  ppo_state/seed1 would train on " in error
    )
    assert (
        "this machine's CPU kind AuthenticAMD avx2+avx512f, not AuthenticAMD avx2, that of "
        "ppo_state/seed0" in error
    )
    # The kind is part of the fingerprint: the variant's check names it, and only it.
    assert "differs from seed0 (fingerprint " in error
    assert "in precision (cpu_features ['avx2'] → ['avx2', 'avx512f'])\n" in error
    assert started == []

    assert sweep.main(_sweep_args(tmp_path, "--allow_mixed")) == 0
    assert started == [1]
    assert "note: --allow_mixed: ppo_state/seed1 would train on this machine's" in (
        capsys.readouterr().err
    )
    results = tmp_path / "results" / "smoke"
    with (results / "summary.csv").open() as handle:
        (row,) = csv.DictReader(handle)
    assert row["fingerprint"].startswith("MIXED: ")
    assert row["cpu_kind"] == (
        "MIXED: AuthenticAMD avx2 (1 runs), AuthenticAMD avx2+avx512f (1 runs)"
    )
    per_run = (results / "per_run.md").read_text()
    assert "| AuthenticAMD avx2 (AMD EPYC) " in per_run
    assert "| AuthenticAMD avx2+avx512f (AMD EPYC) " in per_run


def test_the_studys_verdict_rule_reaches_its_tables(tmp_path):
    rule = json.dumps({"helps_above": 0.5, "hurts_below": 0.5, "exploratory": ["ppo_image"]})
    variants = [
        {"config": str(REPO / "configs/rl/ppo_state.yaml"), "seeds": [0, 1]},
        {"config": str(REPO / "configs/rl/ppo_image.yaml"), "seeds": [0, 1]},
    ]
    config, sweep_yaml, _ = sweep.parse(
        _sweep_args(tmp_path, "--variants", json.dumps(variants), "--verdict", rule)
    )
    assert yaml.safe_load(sweep_yaml)["verdict"]["exploratory"] == ["ppo_image"]
    for variant, success in (("ppo_state", 0.2), ("ppo_image", 0.9)):
        for seed in (0, 1):
            path = sweep.committed_run_csv(config, variant, seed)
            path.parent.mkdir(parents=True, exist_ok=True)
            rows = [f"16,{success},0,8,1.0,0.0", f"32,{success},0,8,2.0,0.0"]
            path.write_text("\n".join([",".join(RUN_CSV_COLUMNS), *rows]) + "\n")
    sweep.write_results(sweep.plan(config), config, sweep_yaml)
    results = tmp_path / "results" / "smoke"
    with (results / "summary.csv").open() as handle:
        verdicts = {row["variant"]: row["verdict_vs_ppo_state"] for row in csv.DictReader(handle)}
    assert verdicts == {"ppo_state": "baseline", "ppo_image": "helps (exploratory)"}
    assert "Verdict, by the study's rule" in (results / "summary.md").read_text()
    # Not in the other measures' folders: the rule reads the headline metric.
    assert "verdict" not in (results / "rollout_success_rate" / "summary.csv").read_text()
    bad = json.dumps({"helps_above": 0.4, "hurts_below": 0.6})
    assert sweep.main(_sweep_args(tmp_path, "--verdict", bad, "--status")) == 2


def test_a_studys_further_comparisons_read_the_rule_against_their_own_baselines(
    tmp_path, capsys, monkeypatch
):
    """PLAN.md's hypotheses against another baseline than the study's (the latent
    study's H2: ppo_dreamer_latent against ppo_image_latent) are written by the sweep,
    in vs_<baseline>/, with the rule's words, instead of by hand."""
    rule = json.dumps({"helps_above": 0.5, "hurts_below": 0.5})
    variants = [
        {"config": str(REPO / f"configs/rl/{name}.yaml"), "seeds": [0, 1], "stage": stage}
        for name, stage in (("ppo_state", 0), ("ppo_dreamer", 0), ("ppo_image", 1))
    ]
    against = json.dumps([{"baseline": "ppo_image", "variants": ["ppo_dreamer"]}])
    args = ["--variants", json.dumps(variants), "--verdict", rule, "--comparisons", against]
    config, sweep_yaml, _ = sweep.parse(_sweep_args(tmp_path, *args))
    assert yaml.safe_load(sweep_yaml)["comparisons"] == json.loads(against)
    results = tmp_path / "results" / "smoke"

    def finish(variant: str, success: float, steps=(16, 32)) -> None:
        for seed in (0, 1):
            path = sweep.committed_run_csv(config, variant, seed)
            path.parent.mkdir(parents=True, exist_ok=True)
            rows = [f"{step},{success},0,8,{step / 16},0.0" for step in steps]
            path.write_text("\n".join([",".join(RUN_CSV_COLUMNS), *rows]) + "\n")

    # The compared pair is evaluated past the budget (as PPO's last rollout runs past
    # SAC's last evaluation in the latent study); the study's baseline is not.
    finish("ppo_state", 0.5)
    finish("ppo_dreamer", 0.2, steps=(16, 32, 40))
    sweep.write_results(sweep.plan(config), config, sweep_yaml)
    assert "no comparison against ppo_image yet" in capsys.readouterr().err
    assert not (results / "vs_ppo_image").exists()
    finish("ppo_image", 0.9, steps=(16, 32, 40))
    # Written without starting a trial (a study run from a pinned checkout, its tables
    # from today's code): ppo_image's CSVs are in, every trial is finished.
    monkeypatch.setattr(sweep, "run_on_ray", lambda *_: pytest.fail("Ray started"))
    monkeypatch.setattr(sweep, "run_serially", lambda *_: pytest.fail("a trial started"))
    assert sweep.main(_sweep_args(tmp_path, *args, "--results_only")) == 0
    assert "no trial started" in capsys.readouterr().out

    def verdicts(folder: Path, baseline: str) -> dict[str, str]:
        with (folder / "summary.csv").open() as handle:
            return {
                row["variant"]: row.get(f"verdict_vs_{baseline}") for row in csv.DictReader(handle)
            }

    assert verdicts(results, "ppo_state") == {
        "ppo_state": "baseline", "ppo_dreamer": "hurts", "ppo_image": "helps"
    }  # fmt: skip
    # Only the comparison's own variants, against its own baseline, under the same rule.
    vs = results / "vs_ppo_image"
    assert verdicts(vs / "success_rate", "ppo_image") == {
        "ppo_image": "baseline", "ppo_dreamer": "hurts"
    }  # fmt: skip
    assert "Verdict, by the study's rule" in (vs / "success_rate" / "summary.md").read_text()
    # Over the study's one budget, the headline's (16–32), not the pair's own (16–40).
    for folder in (results, vs / "success_rate", vs / "rollout_success_rate"):
        budgets = {(row["budget_start_steps"], row["budget_steps"]) for row in _csv_rows(folder)}
        assert budgets == {("16.0", "32.0")}, folder
    assert "is the study's headline table's" in (vs / "success_rate" / "summary.md").read_text()
    # The other measures beside it, without the rule, and no per-run CSVs repeated.
    assert "verdict" not in (vs / "rollout_success_rate" / "summary.csv").read_text()
    assert not (vs / "success_rate" / "runs").exists()

    # A comparison naming a variant the study does not run is refused before any trial.
    wrong = json.dumps([{"baseline": "ppo_image", "variants": ["ppo_dreamer_latent"]}])
    bad = ["--variants", json.dumps(variants), "--comparisons", wrong, "--status"]
    assert sweep.main(_sweep_args(tmp_path, *bad)) == 2
    assert "ppo_dreamer_latent is not a variant of the study" in capsys.readouterr().err
    # So is a headline baseline the study does not run (a misspelt name): its table
    # would have no P and no verdict.
    bad = ["--variants", json.dumps(variants), "--baseline", "ppo_stat", "--status"]
    assert sweep.main(_sweep_args(tmp_path, *bad)) == 2
    assert "baseline: ppo_stat is not a variant of the study" in capsys.readouterr().err
    # A file where the study's results folder should be is named before any trial.
    (tmp_path / "blocked").write_text("x")
    bad = ["--variants", json.dumps(variants), "--results_dir", str(tmp_path / "blocked")]
    assert sweep.main(_sweep_args(tmp_path, *bad, "--results_only")) == 2
    assert "blocked is a file, not a folder" in capsys.readouterr().err


def test_a_studys_own_budget_holds_every_table_to_it_while_a_stage_is_held_back(
    tmp_path, capsys, monkeypatch
):
    """A plan fixes the steps its hypotheses are read over (the latent study's
    16,384–150,000, SAC's end). Without ``budget`` the tables take the finished runs'
    common budget, which moves once a held-back stage joins them; with it, every table
    is read over the plan's steps whichever runs are in yet."""
    variants = [
        {"config": str(REPO / f"configs/rl/{name}.yaml"), "seeds": [0, 1], "stage": stage}
        for name, stage in (
            ("ppo_state", 0), ("ppo_dreamer", 0), ("ppo_image", 1), ("ppo_dreamer_latent", 1)
        )
    ]  # fmt: skip
    against = json.dumps([{"baseline": "ppo_dreamer", "variants": ["ppo_state"]}])
    args = ["--variants", json.dumps(variants), "--comparisons", against]
    config, _, _ = sweep.parse(_sweep_args(tmp_path, *args))
    results = tmp_path / "results" / "smoke"
    for variant, steps in (("ppo_state", (16, 32, 40)), ("ppo_dreamer", (16, 32, 40))):
        for seed in (0, 1):
            path = sweep.committed_run_csv(config, variant, seed)
            path.parent.mkdir(parents=True, exist_ok=True)
            rows = [f"{step},0.5,0,8,{step / 16},0.0" for step in steps]
            path.write_text("\n".join([",".join(RUN_CSV_COLUMNS), *rows]) + "\n")
    # Stage 1's ppo_image seed 0 is in, evaluated to 32 only; its stage's seed is not
    # complete, so it waits outside the tables.
    path = sweep.committed_run_csv(config, "ppo_image", 0)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(",".join(RUN_CSV_COLUMNS) + "\n16,0.5,0,8,1,0.0\n32,0.5,0,8,2,0.0\n")
    monkeypatch.setattr(sweep, "run_serially", lambda *_: pytest.fail("a trial started"))
    monkeypatch.setattr(sweep, "run_on_ray", lambda *_: pytest.fail("Ray started"))
    folders = (
        results,
        results / "rollout_success_rate",
        results / "vs_ppo_dreamer" / "success_rate",
    )

    def budgets() -> set[tuple[str, str]]:
        return {
            (row["budget_start_steps"], row["budget_steps"])
            for folder in folders
            for row in _csv_rows(folder)
        }

    assert sweep.main(_sweep_args(tmp_path, *args, "--results_only")) == 0
    assert budgets() == {("16.0", "40.0")}  # the runs in the tables reach 40
    fixed = [*args, "--budget", "[16, 32]"]
    assert sweep.main(_sweep_args(tmp_path, *fixed, "--results_only")) == 0
    assert budgets() == {("16.0", "32.0")}
    assert (
        "is the study's own (its sweep config's `budget`)" in (results / "summary.md").read_text()
    )
    vs_note = (results / "vs_ppo_dreamer" / "success_rate" / "summary.md").read_text()
    assert "is the study's headline table's (its sweep config's `budget`)" in vs_note
    # The headline names the planned seeds not in its tables, so that no word is read
    # as a verdict from part of them.
    assert (
        "Not every planned seed is in these tables yet: ppo_image 0 of 2, ppo_dreamer_latent "
        "0 of 2" in (results / "summary.md").read_text()
    )
    capsys.readouterr()
    # A budget that is no range of steps, or ends past the study's, is refused before any
    # trial, naming the fix.
    for wrong in ("[32, 16]", "[16, 64]", "[-1, 32]"):
        bad = [*args, "--budget", wrong, "--status"]
        assert sweep.main(_sweep_args(tmp_path, *bad)) == 2
        assert "give [start, end] env steps with 0 <= start < end" in capsys.readouterr().err
    # One within the study's steps but not within its runs' evaluations (none at 8):
    # the error names the runs' range, with no traceback.
    bad = [*args, "--budget", "[8, 32]", "--results_only"]
    assert sweep.main(_sweep_args(tmp_path, *bad)) == 2
    error = capsys.readouterr().err
    assert "not a range within these runs' common evaluations, 16–40" in error
    assert "Traceback" not in error


def _csv_rows(folder: Path) -> list[dict[str, str]]:
    with (folder / "summary.csv").open() as handle:
        return list(csv.DictReader(handle))


def _attempts(tmp_path: Path, seed: int) -> Path:
    return tmp_path / "results" / "smoke" / "attempts" / "ppo_state" / f"seed{seed}"


def test_every_attempt_is_kept_and_the_first_to_reach_the_budget_counts(
    tmp_path, monkeypatch, capsys
):
    monkeypatch.setattr(sweep, "run_on_ray", lambda *_: pytest.fail("Ray started"))
    snapshot = _sweep_args(tmp_path, "--snapshot")
    # Seed 0: one attempt, resumed once; its machine is lost after its last evaluation,
    # before it handed its results back.
    assert rl_main(_smoke_rl_args(tmp_path, 0, 16)) == 0
    assert sweep.main(snapshot) == 0
    assert rl_main([*_smoke_rl_args(tmp_path, 0, 32), "--resume", "true"]) == 0
    assert sweep.main(snapshot) == 0
    shutil.rmtree(tmp_path / "runs" / "ppo_state" / "seed0")
    # Seed 1: a first attempt lost at 16 steps, then started over from step 0.
    assert rl_main(_smoke_rl_args(tmp_path, 1, 16)) == 0
    assert sweep.main(snapshot) == 0
    shutil.rmtree(tmp_path / "runs" / "ppo_state" / "seed1")
    assert rl_main(_smoke_rl_args(tmp_path, 1, 32)) == 0
    assert sweep.main(snapshot) == 0

    steps = {
        (seed, path.name): [row["step"] for row in read_evaluations(path)]
        for seed in (0, 1)
        for path in sorted(_attempts(tmp_path, seed).glob("attempt*.csv"))
    }
    assert steps == {
        (0, "attempt1.csv"): [16, 32],
        (1, "attempt1.csv"): [16],
        (1, "attempt2.csv"): [16, 32],
    }
    recorded = json.loads((_attempts(tmp_path, 0) / "attempt1.fingerprint.json").read_text())
    assert [start["step"] for start in recorded["starts"]] == [0, 16]  # both starts, one attempt

    # Seed 0 reached the budget in its attempt: it counts, from the attempt, and is not
    # trained again; seed 1 counts from its run directory.
    trials = sweep.plan(_config(tmp_path))
    assert [(t.status, t.step) for t in trials] == [("finished", 32), ("finished", 32)]
    assert trials[0].source == _attempts(tmp_path, 0) / "attempt1.csv"
    capsys.readouterr()
    assert sweep.main(_sweep_args(tmp_path)) == 0
    results = tmp_path / "results" / "smoke"
    stored = read_evaluations(results / "runs" / "ppo_state" / "seed0.csv")
    assert stored == read_evaluations(_attempts(tmp_path, 0) / "attempt1.csv")
    commits = dict(line.split(" ", 1) for line in (results / "commit.txt").read_text().splitlines())
    assert commits["ppo_state/seed0"].endswith(" from step 16")  # its resume, from its starts
    summary = (results / "summary.md").read_text()
    attempts = [
        [cell.strip() for cell in line.strip("|").split("|")]
        for line in summary.split("## Attempts")[1].splitlines()
        if line.startswith("| ppo_state")
    ]
    assert [(row[1], row[2], row[5], row[7]) for row in attempts] == [
        ("0", "1", "32", "yes"),
        ("1", "1", "16", "no: reached step 16 of 32"),
        ("1", "2", "32", "yes"),
    ]


def test_a_start_from_step_0_again_in_its_own_run_directory_replaces_no_kept_row(tmp_path):
    from src.study.attempts import _started, read_attempts, record_attempt, rows_of_csv_text

    def start(step: int, at: str) -> dict:
        return {"step": step, "started_at": at, "fingerprint": "f", "commit": "c"}

    def rows(*lines: str) -> list[dict[str, float]]:
        return rows_of_csv_text(",".join(RUN_CSV_COLUMNS) + "\n" + "".join(lines))

    a, b, c, d = (start(0, "t1"), start(0, "t2"), start(0, "t3"), start(16, "t4"))
    row16, row16_again = "16,0.5,0,8,1,0.0\n", "16,0.1,0,8,1,0.0\n"
    snapshots = [
        ([a], []),  # stopped before its first checkpoint and evaluation,
        ([a, b], []),  # so its start again from step 0 is the same attempt
        ([a, b], rows(row16)),
        # An evaluation before the first checkpoint (a config with eval.freq below
        # checkpoint_freq), then a start from step 0 again: another attempt, which keeps
        # the first attempt's row at 16 where its own row at 16 differs.
        ([a, b, c], []),
        ([a, b, c], rows(row16_again)),
        ([a, b, c, d], rows(row16_again, "32,0.5,0,8,2,0.0\n")),  # its resume
        ([start(0, "t5")], []),  # a run directory lost with its machine
    ]
    names = [
        record_attempt(tmp_path, found, {"starts": starts, "fingerprints": {}}).name
        for starts, found in snapshots
    ]
    assert names == ["attempt1.csv"] * 3 + ["attempt2.csv"] * 3 + ["attempt3.csv"]
    first, second, third = read_attempts(tmp_path)
    assert [(row["step"], row["success_rate"]) for row in first.rows] == [(16, 0.5)]
    assert [row["step"] for row in second.rows] == [16, 32]
    assert second.rows[0]["success_rate"] == 0.1
    assert _started(first, []) == "t1 (again from step 0, before a first checkpoint, at t2)"
    assert _started(second, [first]) == "t3"
    assert _started(third, [first, second]) == "t5"


def test_the_trial_module_imports_nothing_of_the_project_at_its_top():
    # A Ray trial's worker imports it before training: what it loads of src/ would join
    # the run's fingerprint, and a Ray trial would record another than a serial one.
    # Nothing beyond what the package's own first import loads, which rl loads too.
    code = (
        "import sys; import {}; "
        "print(' '.join(sorted(m for m in sys.modules if m == 'src' or m.startswith('src.'))))"
    )

    def loaded(module: str) -> set[str]:
        out = subprocess.run(
            [sys.executable, "-c", code.format(module)],
            cwd=REPO, capture_output=True, text=True, check=True,
        ).stdout  # fmt: skip
        return set(out.split())

    assert loaded("src.study.trials") - loaded("src") == {"src.study", "src.study.trials"}


WATCHER = REPO / "scripts" / "commit_study_results.sh"


def _git(repo: Path, *args: str) -> str:
    return subprocess.run(
        ["git", "-C", str(repo), *args], check=True, capture_output=True, text=True
    ).stdout


# ≈ 30 s on this 2-core EPYC: the sweep's start and its trial's first evaluations, and one
# pass of the watcher (its snapshot plans the study).
@pytest.mark.slow
def test_a_lost_machine_loses_no_evaluation_row_the_watcher_committed(tmp_path):
    # A checkout of its own, so the watcher commits there and nowhere else.
    repo = tmp_path / "checkout"
    (repo / "scripts").mkdir(parents=True)
    shutil.copy(WATCHER, repo / "scripts" / WATCHER.name)
    (repo / "results" / "smoke").mkdir(parents=True)
    (repo / "results" / "smoke" / "README.md").write_text("hand-written\n")
    _git(repo, "init", "-q")
    smoke = yaml.safe_load(SMOKE.read_text())
    smoke["variants"] = [{"config": str(REPO / "configs/rl/ppo_state.yaml"), "seeds": [0]}]
    smoke["total_timesteps"] = 1_000_000  # it is killed long before
    config = tmp_path / "smoke.yaml"
    config.write_text(yaml.safe_dump(smoke))
    identity = {f"GIT_{who}_{what}": value for who in ("AUTHOR", "COMMITTER")
                for what, value in (("NAME", "t"), ("EMAIL", "t@t"))}  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(REPO), "PYTHON": sys.executable, **identity}
    run_dir = repo / "runs" / "ppo_state" / "seed0"
    with (tmp_path / "sweep.log").open("w") as log:
        driver = subprocess.Popen(
            [sys.executable, "-m", "src.cli", "sweep", "--config", str(config),
             "--runner", "serial"],
            cwd=repo, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
        )  # fmt: skip
    try:
        deadline = time.monotonic() + 300
        evaluations = run_dir / EVALUATIONS_CSV
        while len(read_evaluations(evaluations) if evaluations.is_file() else []) < 2:
            assert driver.poll() is None, (tmp_path / "sweep.log").read_text()
            assert time.monotonic() < deadline, (tmp_path / "sweep.log").read_text()
            time.sleep(0.5)
        # The trial is paused while the watcher passes: the watcher runs at nice 19, and
        # with the trial on one core and the suite's other worker on the other it would
        # get next to no CPU. What it commits is the rows written so far either way.
        os.killpg(driver.pid, signal.SIGSTOP)
        watch = {**env, "WATCH_ONCE": "1", "WATCH_SETTLE_S": "0"}
        subprocess.run(
            ["bash", str(repo / "scripts" / WATCHER.name), "smoke", str(config)],
            cwd=repo, env=watch, check=True, capture_output=True, timeout=180,
        )  # fmt: skip
        assert driver.poll() is None, "the trial ended before its machine was lost"
    finally:
        # The machine is lost: the driver and its trial die at once, the run directory
        # with them.
        os.killpg(driver.pid, 9)
        driver.wait()
    shutil.rmtree(repo / "runs")

    committed = _git(repo, "show", "HEAD:results/smoke/attempts/ppo_state/seed0/attempt1.csv")
    rows = list(csv.DictReader(committed.splitlines()))
    assert len(rows) >= 2 and [int(row["step"]) for row in rows[:2]] == [16, 32]
    assert tuple(rows[0]) == RUN_CSV_COLUMNS
    files = _git(repo, "show", "--name-only", "--format=%s", "HEAD").split()
    assert "results/smoke/attempts/ppo_state/seed0/attempt1.fingerprint.json" in files
    assert "results/smoke/README.md" not in files  # the hand-written files are left alone


def test_status_estimates_the_time_left_at_the_pace_of_the_finished_runs(tmp_path):
    from src.study.progress import time_left
    from src.study.sweep_config import Trial

    def trial(variant, seed, status, step=0, seconds=None, committed=False, last_step=32):
        run_dir = tmp_path / variant / f"seed{seed}"
        if seconds is None:
            return Trial(variant, seed, run_dir, [], status, step)
        # A finished run's clock: in its run directory, or in its committed CSV where the
        # directory is gone.
        path = tmp_path / "csv" / f"{variant}{seed}.csv" if committed else run_dir / EVALUATIONS_CSV
        path.parent.mkdir(parents=True, exist_ok=True)
        rows = f"16,0,{seconds / 2}\n{last_step},1,{seconds}\n"
        path.write_text("step,success_rate,wall_clock_s\n" + rows)
        return Trial(
            variant, seed, run_dir, [], status, step, source=path if committed else run_dir
        )

    trials = [
        trial("a", 0, "finished", 32, seconds=1000),
        trial("a", 1, "finished", 32, seconds=2000, committed=True),
        # Trained to 64 in 4,000 s (an earlier, longer budget): 2,000 s of it for 32.
        trial("a", 4, "finished", 64, seconds=4000, last_step=64),
        trial("a", 2, "resume", 8),  # a quarter trained: 0.75 of a's 1,667 s
        trial("a", 3, "new"),
        trial("b", 0, "running", 16),
        trial("b", 1, "new"),
    ]
    line = time_left(trials, 32)
    assert line.startswith(f"time left: about {(0.75 + 1) * 5000 / 3 / 3600:.1f} h for 2 of the 4 ")
    assert "(a 1667 s)" in line and line.endswith("no finished run with a wall-clock yet: b")
    # A finished run whose CSV cannot be read counts as one without a clock, not an error.
    broken = trial("c", 0, "finished", 32, seconds=10)
    (broken.source / EVALUATIONS_CSV).write_text("not,a\ncsv\n")
    assert time_left([broken, trial("c", 1, "new")], 32).startswith("time left: not estimated")
    assert time_left(trials[3:], 32).startswith("time left: not estimated")
    # Every trial left of a variant without a finished run: nothing estimated, and the
    # finished variants' pace is not listed.
    only_b = time_left([*trials[:3], *trials[5:]], 32)
    why = "no finished run with a wall-clock yet of b"
    assert only_b == f"time left: not estimated, {why} (2 trials left)"
    assert time_left(trials[:2], 32) == "time left: none, every trial is finished"
