"""``compare`` on synthetic runs with known curves."""

from __future__ import annotations

import csv
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from torch.utils.tensorboard import SummaryWriter

from src.cli import main as cli_main
from src.rl.evaluations import EVALUATION_COLUMNS, EVALUATIONS_CSV, SAMPLED_COLUMNS
from src.study.compare import RUN_CSV_COLUMNS, main

REPO = Path(__file__).resolve().parents[1]
STEPS = [1000, 2000, 3000, 4000]
# variant -> seed -> success at env steps 1000, 2000, …; slow seed 1 stopped at 3000, so
# every figure is taken over 1000–3000.
CURVES = {
    "fast": {
        0: [0.0, 0.5, 1.0, 1.0],
        1: [0.0, 0.0, 0.96, 1.0],
        2: [0.2, 0.95, 0.9, 1.0],
        3: [0.0, 0.0, 0.0, 0.5],
    },
    "slow": {0: [0.0, 0.0, 0.0, 0.4], 1: [0.0, 0.1, 0.2]},
}
FAST = ["--reps", "200"]


def _write_run(run_dir, values, seconds_per_step=0.01, steps=STEPS):
    writer = SummaryWriter(str(run_dir))
    for step, value in zip(steps, values, strict=False):
        writer.add_scalar("eval/success_rate", value, step)
        writer.add_scalar("eval/sparse_return", value, step)
        writer.add_scalar("eval/episode_length", 280 * (1 - value / 2), step)
        writer.add_scalar("time/elapsed_s", step * seconds_per_step, step)
    writer.close()


@pytest.fixture
def runs(tmp_path):
    root = tmp_path / "runs"
    for variant, seeds in CURVES.items():
        for seed, values in seeds.items():
            _write_run(root / variant / f"seed{seed}", values, 0.01 if variant == "fast" else 0.02)
    return root


def _rows(path):
    with path.open() as handle:
        return {row["variant"]: row for row in csv.DictReader(handle)}


def test_compare_at_the_common_budget_with_iqm_and_intervals(runs, tmp_path, capsys):
    out = tmp_path / "results"
    assert main([str(runs), "--out", str(out), "--baseline", "slow", *FAST]) == 0
    last_line = capsys.readouterr().out.strip().splitlines()[-1]
    assert last_line.startswith(f"wrote {out / 'learning_curves.png'} {out / 'summary.md'}")
    assert f"{out / 'per_run.md'}, 6 per-run CSVs" in last_line
    assert last_line.endswith(
        f", 6 per-run CSVs in {out / 'runs'} and their TensorBoard runs in {out / 'tensorboard'}"
    )
    assert (out / "learning_curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "| fast " in (out / "summary.md").read_text()
    # Every seed's own figures, the ones the summary aggregates.
    table = (out / "per_run.md").read_text().splitlines()
    per_run = {
        tuple(cells[:2]): cells[2:]
        for cells in ([cell.strip() for cell in line.strip("|").split("|")] for line in table[2:8])
    }
    # first ≥ 0.9, AUC, final success, max success, last step, wall-clock s, fingerprint
    # and CPU (these runs record none).
    unknown = ["unknown", "unknown"]
    assert per_run[("fast", "seed2")] == ["2000", "0.750", "0.90", "1.00", "4000", "40", *unknown]
    assert per_run[("fast", "seed3")] == ["never", "0.000", "0.00", "0.50", "4000", "40", *unknown]
    assert per_run[("slow", "seed1")] == ["never", "0.100", "0.20", "0.20", "3000", "60", *unknown]
    assert len(per_run) == 6 and table[8] == ""

    rows = _rows(out / "summary.csv")
    fast, slow = rows["fast"], rows["slow"]
    assert float(fast["budget_steps"]) == 3000 and float(fast["budget_start_steps"]) == 1000
    # First step ≥ 0.9 within the budget: 3000, 3000, 2000, never (censored at 3000).
    assert (fast["seeds"], fast["reached"], fast["threshold"]) == ("4", "3/4", "0.9")
    assert float(fast["steps_to_threshold_iqm"]) == 3000  # the middle two of 2000, 3000 × 3
    assert float(fast["steps_to_threshold_mean"]) == 2750
    assert float(fast["steps_to_threshold_low"]) <= 2750 <= float(fast["steps_to_threshold_high"])
    # Final success at 3000 (seed 3's 0.5 at 4000 is past the budget): 1, 0.96, 0.9, 0.
    assert float(fast["final_success_iqm"]) == pytest.approx(0.93)
    assert float(fast["final_success_mean"]) == pytest.approx(0.715)
    assert slow["reached"] == "0/2" and float(slow["steps_to_threshold_iqm"]) == 3000
    # Slow seed 1 over 1000–3000: trapezoids (0 + 0.1) / 2 + (0.1 + 0.2) / 2 over 2 × 1000.
    assert float(slow["auc_mean"]) == pytest.approx((0.0 + 0.1) / 2)
    # AUCs fast 0.5, 0.24, 0.75, 0 against slow 0, 0.1: 6.5 of 8 pairs (a tie is half).
    assert float(fast["p_improvement_vs_slow"]) == pytest.approx(6.5 / 8)
    assert float(slow["p_improvement_vs_slow"]) == pytest.approx(0.5)
    low, high = float(fast["p_improvement_vs_slow_low"]), float(fast["p_improvement_vs_slow_high"])
    assert 0 <= low <= 6.5 / 8 <= high <= 1
    assert float(fast["wall_clock_s_per_100k"]) == pytest.approx(1000)
    assert float(slow["wall_clock_s_per_100k"]) == pytest.approx(2000)


def test_per_run_csvs_hold_every_evaluation_and_compare_again(runs, tmp_path):
    out = tmp_path / "results"
    assert main([str(runs), "--out", str(out), *FAST]) == 0
    with (out / "runs" / "fast" / "seed3.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    # A run without sampled-action evaluations has no sampled columns.
    assert tuple(rows[0]) == RUN_CSV_COLUMNS
    assert [int(row["step"]) for row in rows] == STEPS  # past the budget too
    assert float(rows[-1]["success_rate"]) == 0.5 and float(rows[-1]["wall_clock_s"]) == 40

    again = tmp_path / "again"
    assert main([str(out / "runs"), "--out", str(again), *FAST]) == 0
    assert (again / "summary.csv").read_text() == (out / "summary.csv").read_text()
    assert "p_improvement_vs_ppo_state" not in (out / "summary.csv").read_text()


def test_training_rollout_success_is_a_second_metric_kept_in_the_run_csvs(tmp_path, capsys):
    # Evaluations say 0 throughout; the training rollouts (logged every 500 steps, as
    # PPO logs each rollout) reach 0.9 at 1500, which the evaluation at 2000 sees.
    run_dir = tmp_path / "runs" / "v" / "seed0"
    _write_run(run_dir, [0.0, 0.0, 0.0], steps=[1000, 2000, 3000])
    writer = SummaryWriter(str(run_dir))
    for step, value in zip([500, 1000, 1500, 2500, 3000], [0.1, 0.2, 0.9, 1.0, 0.8], strict=True):
        writer.add_scalar("rollout/success_rate", value, step)
    writer.close()
    (run_dir / EVALUATIONS_CSV).write_text(
        ",".join(EVALUATION_COLUMNS) + "\n1000,0,0,280,10\n2000,0,0,280,20\n3000,0,0,280,30\n"
    )
    out = tmp_path / "results"
    args = [str(tmp_path / "runs"), "--out", str(out), "--metric", "rollout_success_rate", *FAST]
    assert main(args) == 0
    row = _rows(out / "summary.csv")["v"]
    assert float(row["steps_to_threshold_iqm"]) == 2000
    assert float(row["final_success_iqm"]) == pytest.approx(0.8)
    assert "training-rollout success" in (out / "summary.md").read_text()
    with (out / "runs" / "v" / "seed0.csv").open() as handle:
        rollout = [float(r["rollout_success_rate"]) for r in csv.DictReader(handle)]
    assert rollout == pytest.approx([0.2, 0.9, 0.8])
    # The committed CSV compares again by either metric, with no events in sight.
    again = tmp_path / "again"
    assert (
        main([str(out / "runs"), "--out", str(again), "--metric", "rollout_success_rate", *FAST])
        == 0
    )
    assert (again / "summary.csv").read_text() == (out / "summary.csv").read_text()

    # A per-run CSV from before the column has no rollout success: named, not guessed.
    old = tmp_path / "old" / "v"
    old.mkdir(parents=True)
    (old / "seed0.csv").write_text(",".join(EVALUATION_COLUMNS) + "\n1000,0,0,280,10\n")
    capsys.readouterr()
    args = [str(old), "--out", str(tmp_path / "r"), "--metric", "rollout_success_rate", *FAST]
    assert cli_main(["compare", *args]) == 2
    assert "no rollout_success_rate at every evaluation of v/seed0" in capsys.readouterr().err


def test_a_comparison_without_out_goes_to_outputs_not_into_the_committed_results(
    runs, tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    assert main(["runs", *FAST]) == 0
    assert (tmp_path / "outputs" / "compare" / "summary.md").is_file()
    assert not (tmp_path / "results").exists()
    assert main(["runs", *FAST, "--overwrite"]) == 0  # its CSVs are not read back as runs


def test_sampled_action_evaluations_compare_as_a_metric_of_their_own(tmp_path):
    run_dir = tmp_path / "runs" / "v" / "seed0"
    header = ",".join(EVALUATION_COLUMNS + SAMPLED_COLUMNS)
    (run_dir).mkdir(parents=True)
    (run_dir / EVALUATIONS_CSV).write_text(
        header + "\n1000,1,1,200,10,0,0\n2000,1,1,150,20,0.5,0.5\n3000,1,1,150,30,1,1\n"
    )
    out = tmp_path / "results"
    args = [str(tmp_path / "runs"), "--out", str(out), "--metric", "sampled_success_rate"]
    assert main([*args, *FAST]) == 0
    row = _rows(out / "summary.csv")["v"]
    assert float(row["steps_to_threshold_iqm"]) == 3000  # sampled: 0.9 first at 3000
    assert "sampled actions" in (out / "summary.md").read_text()
    with (out / "runs" / "v" / "seed0.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert [float(r["sampled_success_rate"]) for r in rows] == [0.0, 0.5, 1.0]
    assert main([str(tmp_path / "runs"), "--out", str(tmp_path / "mean"), *FAST]) == 0
    assert float(_rows(tmp_path / "mean" / "summary.csv")["v"]["steps_to_threshold_iqm"]) == 1000


def test_a_runs_evaluations_csv_wins_over_its_events(tmp_path):
    run_dir = tmp_path / "runs" / "v" / "seed0"
    _write_run(run_dir, [0.0, 0.0])
    (run_dir / EVALUATIONS_CSV).write_text(
        ",".join(EVALUATION_COLUMNS) + "\n1000,0.5,0.5,200,10\n2000,1.0,1.0,150,20\n"
    )
    out = tmp_path / "results"
    assert main([str(tmp_path / "runs"), "--out", str(out), *FAST]) == 0
    assert float(_rows(out / "summary.csv")["v"]["steps_to_threshold_iqm"]) == 2000


def test_a_resumed_run_keeps_the_latest_value_of_a_repeated_step(tmp_path):
    run_dir = tmp_path / "runs" / "resumed" / "seed0"
    _write_run(run_dir, [0.0, 0.2], steps=[1000, 2000])
    # Killed after its 2000-step eval, resumed from the 1000-step checkpoint.
    _write_run(run_dir, [0.5, 1.0], steps=[2000, 3000])
    out = tmp_path / "results"
    assert main([str(tmp_path / "runs"), "--out", str(out), "--threshold", "0.5", *FAST]) == 0
    row = _rows(out / "summary.csv")["resumed"]
    assert float(row["steps_to_threshold_iqm"]) == 2000


def test_runs_without_common_steps_are_an_error(tmp_path, capsys):
    _write_run(tmp_path / "runs" / "early" / "seed0", [0.0, 0.1], steps=[1000, 2000])
    _write_run(tmp_path / "runs" / "late" / "seed0", [0.0, 0.1], steps=[3000, 4000])
    args = [str(tmp_path / "runs"), "--out", str(tmp_path / "results"), *FAST]
    assert cli_main(["compare", *args]) == 2
    assert "share no evaluated steps" in capsys.readouterr().err


HEADER = ",".join(EVALUATION_COLUMNS)
A_DIRECTORY = "<a directory>"
# What a user can get wrong, and what the error line says: each is status 2, as the
# README promises for every error the project raises on purpose. (path given, what is
# there: None for nothing, options.)
USER_ERRORS = {
    "no runs with evaluations under": ("empty", A_DIRECTORY, []),
    "does not exist": ("missing", None, []),
    "it has no step column": ("v/seed0.csv", "success_rate\n0.5\n", []),
    "line 2: could not convert string to float: 'half'": (
        "v/seed0.csv",
        f"{HEADER}\n1000,half,0,280,10\n",
        [],
    ),
    "line 3: the header names 5 columns": (
        "v/seed0.csv",
        f"{HEADER}\n1000,0.5,0,280,10\n2000,0.5\n",
        [],
    ),
    "is not a CSV text file": ("v/seed0.csv", b"step\n\xff\xfe\x81\n", []),
    # A committed per-run CSV holding only its header is not a run to leave out unsaid.
    "v/seed0.csv is a per-run CSV with no evaluation rows, only its header: restore it": (
        "v/seed0.csv",
        f"{HEADER}\n",
        [],
    ),
    # Rows no run writes: two runs' rows in one file, a success rate of 7.
    "v/seed0.csv holds step 1000 twice": (
        "v/seed0.csv",
        f"{HEADER}\n1000,0.5,0,280,10\n1000,0.5,0,280,10\n",
        [],
    ),
    "v/seed0.csv: success_rate 7.0 at step 1000 is no success rate": (
        "v/seed0.csv",
        f"{HEADER}\n1000,7.0,0,280,10\n",
        [],
    ),
    "is a file, not a directory": ("v/seed0.csv", f"{HEADER}\n1000,0.5,0,280,10\n", ["--out"]),
    "--threshold 1.5: a success rate": ("empty", A_DIRECTORY, ["--threshold", "1.5"]),
    # A number of tasks is a threshold for the sparse return only, which it names.
    "--threshold 4: a success rate, in (0, 1], for --metric success_rate (a number of tasks "
    "completed, such as 4, is a threshold for --metric sparse_return)": (
        "empty",
        A_DIRECTORY,
        ["--threshold", "4"],
    ),
    "--threshold 4: a success rate, in (0, 1], for --metric rollout_success_rate": (
        "empty",
        A_DIRECTORY,
        ["--threshold", "4", "--metric", "rollout_success_rate"],
    ),
    # A success rate's default 0.9 is no number of tasks: the sparse return needs one.
    "--metric sparse_return needs --threshold: a number of tasks completed": (
        "empty",
        A_DIRECTORY,
        ["--metric", "sparse_return"],
    ),
    "--threshold 0: tasks completed per episode, above 0": (
        "empty",
        A_DIRECTORY,
        ["--threshold", "0", "--metric", "sparse_return"],
    ),
    "--reps 0: at least 1": ("empty", A_DIRECTORY, ["--reps", "0"]),
}


@pytest.mark.parametrize("message", USER_ERRORS)
def test_a_users_error_is_an_error_line_and_status_2(message, tmp_path, capsys):
    path, content, options = USER_ERRORS[message]
    target = tmp_path / path
    if content == A_DIRECTORY:
        target.mkdir()
    elif content is not None:
        target.parent.mkdir(parents=True)
        write = target.write_bytes if isinstance(content, bytes) else target.write_text
        write(content)
    if options == ["--out"]:  # a file where the results would go
        (tmp_path / "file").write_text("not a directory")
        options = ["--out", str(tmp_path / "file")]
    else:
        options = ["--out", str(tmp_path / "results"), *options]
    assert cli_main(["compare", str(target), *FAST, *options]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and "Traceback" not in err


def test_intervals_do_not_depend_on_numpys_global_generator(monkeypatch):
    import numpy as np

    from src.study import stats

    scores = np.array([0.5, 0.24, 0.75, 0.0, 0.31, 0.9, 0.62, 0.13])
    # Monte Carlo (nothing enumerated): drawn from a generator of its own, seeded.
    monkeypatch.setattr(stats, "EXACT_RESAMPLES", 0)
    np.random.seed(1)
    first = stats.iqm_interval(scores, 200, seed=0)
    np.random.seed(2)
    state = np.random.get_state()
    assert stats.iqm_interval(scores, 200, seed=0) == first
    assert np.array_equal(np.random.get_state()[1], state[1])  # and left untouched
    assert first.method == stats.MONTE_CARLO and first.mc_se < stats.MC_STANDARD_ERROR


def test_the_figure_shows_every_seed_beside_the_iqm_and_the_baseline_first(runs):
    import matplotlib.pyplot as plt
    import numpy as np

    from src.study.compare import find_runs, load_run
    from src.study.figure import learning_curves_figure

    variants: dict = {}
    for variant, name, source in find_runs([runs]):
        variants.setdefault(variant, []).append(load_run(variant, name, source))
    figure = learning_curves_figure(variants, 0.9, 3000, 200, baseline="slow")
    try:
        panels = [axis for axis in figure.axes if axis.get_visible()]
        assert [axis.get_title().splitlines() for axis in panels] == [
            ["slow", "2 seeds, 0 reached 0.9"],
            ["fast", "4 seeds, 3 reached 0.9"],
        ]
        slow, fast = ({line.get_gid(): line for line in axis.lines} for axis in panels)
        # Each run to its own last evaluation, the variant's IQM as far as all its runs
        # reach (the middle two of fast's four seeds; slow's two averaged), and the
        # baseline's IQM in the other panel only.
        for name, values in CURVES["fast"].items():
            assert np.allclose(fast[f"run seed{name}"].get_ydata(), values)
        assert np.allclose(fast["iqm"].get_ydata(), [0.0, 0.25, 0.93, 1.0])
        assert np.allclose(fast["baseline iqm"].get_ydata(), [0.0, 0.05, 0.1])
        assert np.allclose(slow["iqm"].get_ydata(), [0.0, 0.05, 0.1])
        assert "baseline iqm" not in slow and list(slow["run seed1"].get_xdata()) == STEPS[:3]
    finally:
        plt.close(figure)


# Per-run CSVs as compare commits them: variant → seed → rows of RUN_CSV_COLUMNS. The
# first evaluation of fast seed 0 came before any training episode ended: no rollout
# success there, so TensorBoard gets no point for it.
NAN = float("nan")
RUN_CSVS = {
    "fast": {
        0: [(1000, 0.0, 0.0, 280, 10.5, NAN), (2000, 0.5, 0.5, 200, 21.25, 0.2)],
        1: [(1000, 0.1, 0.1, 270, 11.0, 0.1), (2000, 0.9, 0.9, 150, 22.0, 0.6)],
    },
    "slow": {0: [(1000, 0.0, 0.0, 280, 20.0, 0.0), (2000, 0.2, 0.2, 260, 40.0, 0.1)]},
}


def _write_run_csvs(root, runs=RUN_CSVS):
    for variant, seeds in runs.items():
        for seed, rows in seeds.items():
            path = root / variant / f"seed{seed}.csv"
            path.parent.mkdir(parents=True, exist_ok=True)
            lines = [",".join(RUN_CSV_COLUMNS), *(",".join(map(str, row)) for row in rows)]
            path.write_text("\n".join(lines) + "\n")


def _tensorboard_runs(directory):
    """What ``tensorboard --logdir directory`` lists: its runs, by their path."""
    from tensorboard.backend.event_processing.event_multiplexer import EventMultiplexer

    multiplexer = EventMultiplexer(size_guidance={"scalars": 0})  # 0: every point
    multiplexer.AddRunsFromDirectory(str(directory))
    multiplexer.Reload()
    return multiplexer


def _session_hparams(multiplexer, run):
    from tensorboard.plugins.hparams import metadata

    content = multiplexer.GetAccumulator(run).PluginTagToContent(metadata.PLUGIN_NAME)
    start = metadata.parse_session_start_info_plugin_data(content[metadata.SESSION_START_INFO_TAG])
    return {key: getattr(value, value.WhichOneof("kind")) for key, value in start.hparams.items()}


def test_tensorboard_holds_every_runs_points_and_hparams(tmp_path):
    _write_run_csvs(tmp_path / "csvs")
    out = tmp_path / "results"
    assert main([str(tmp_path / "csvs"), "--out", str(out), *FAST]) == 0

    tensorboard = _tensorboard_runs(out / "tensorboard")
    assert sorted(tensorboard.Runs()) == ["fast/seed0", "fast/seed1", "slow/seed0"]
    tags = {"eval/success_rate": 1, "eval/episode_length": 3, "rollout/success_rate": 5}
    for variant, seeds in RUN_CSVS.items():
        for seed, rows in seeds.items():
            run = f"{variant}/seed{seed}"
            for tag, column in tags.items():
                logged = [row for row in rows if row[column] == row[column]]  # not NaN
                points = tensorboard.Scalars(run, tag)
                assert [point.step for point in points] == [row[0] for row in logged]
                assert [point.value for point in points] == pytest.approx(
                    [row[column] for row in logged]
                )
                # Wall time is the run's training clock: the "relative" axis is training time.
                assert [point.wall_time for point in points] == [row[4] for row in logged]
            assert _session_hparams(tensorboard, run) == {"variant": variant, "seed": seed}
    rollout = tensorboard.Scalars("fast/seed0", "rollout/success_rate")
    assert [point.step for point in rollout] == [2000]

    # The events are the runs: compared as training runs, they give the same summary;
    # the study's folder, the export beside its CSVs, compares as its CSVs.
    for given in (out / "tensorboard", out):
        again = tmp_path / "again" / given.name
        assert main([str(given), "--out", str(again), *FAST]) == 0
        assert (again / "summary.csv").read_text() == (out / "summary.csv").read_text()

    # The same CSVs give the same bytes, and a new comparison replaces the whole export:
    # slow left out, it is gone, and nothing half-written is left beside it.
    def event_files(root):
        return {
            str(path.relative_to(root)): path.read_bytes()
            for path in sorted(root.rglob("*.compare"))
        }

    before = event_files(out / "tensorboard")
    again = [str(tmp_path / "csvs"), "--out", str(out), *FAST, "--overwrite"]
    assert main(again) == 0
    assert event_files(out / "tensorboard") == before and len(before) == 3
    shutil.rmtree(tmp_path / "csvs" / "slow")
    assert main(again) == 0
    assert sorted(event_files(out / "tensorboard")) == [
        "fast/seed0/events.out.tfevents.0.compare",
        "fast/seed1/events.out.tfevents.0.compare",
    ]
    assert sorted(path.name for path in out.iterdir()) == [
        "learning_curves.png",
        "per_run.md",
        "runs",
        "summary.csv",
        "summary.md",
        "tensorboard",
    ]


def test_the_figure4_study_is_in_tensorboard_as_its_committed_csvs_say(tmp_path):
    """``tensorboard --logdir results/figure4/tensorboard`` lists all 26 runs, and the
    committed event files are what compare writes from the committed CSVs today."""
    from src.study.compare import find_runs, load_run, tensorboard_run
    from src.study.tensorboard_export import write_tensorboard

    study = Path(__file__).resolve().parents[1] / "results" / "figure4"
    csvs = sorted((study / "runs").rglob("seed*.csv"))
    names = sorted(f"{path.parent.name}/{path.stem}" for path in csvs)
    assert len(names) == 26
    assert sorted(_tensorboard_runs(study / "tensorboard").Runs()) == names
    runs = [load_run(*found) for found in find_runs([study / "runs"])]
    written = write_tensorboard([tensorboard_run(run) for run in runs], tmp_path / "tb")
    assert len(written) == 26
    for path in written:
        committed = study / "tensorboard" / path.relative_to(tmp_path / "tb")
        assert path.read_bytes() == committed.read_bytes(), committed


# Four-task runs as per-run CSVs: variant → seed → tasks completed per evaluation episode
# (the sparse return, 0–4) at env steps 1000–4000; their success rates (all four done)
# stay low, so a figure taken over success would differ from every one below.
FOUR_TASKS = {
    "ppo_state_four_tasks": {0: [0.0, 1.0, 2.0, 2.5], 1: [0.0, 0.5, 1.5, 2.0]},
    "shaped": {
        0: [0.0, 2.0, 4.0, 4.0],
        1: [1.0, 4.0, 3.5, 4.0],
        2: [0.0, 1.0, 2.0, 4.0],
        3: [0.0, 0.0, 0.0, 1.0],
    },
}


def test_tasks_completed_is_a_metric_with_a_threshold_above_1(tmp_path, capsys):
    import matplotlib.pyplot as plt

    from src.study.compare import find_runs, load_run
    from src.study.figure import learning_curves_figure

    csvs = {
        variant: {
            seed: [
                (step, 1.0 if tasks == 4 else 0.0, tasks, 600, step / 100, 0.0)
                for step, tasks in zip(STEPS, values, strict=True)
            ]
            for seed, values in seeds.items()
        }
        for variant, seeds in FOUR_TASKS.items()
    }
    _write_run_csvs(tmp_path / "csvs", csvs)
    out = tmp_path / "results"
    args = [str(tmp_path / "csvs"), "--out", str(out), "--baseline", "ppo_state_four_tasks"]
    assert main([*args, "--metric", "sparse_return", "--threshold", "4", *FAST]) == 0
    rows = _rows(out / "summary.csv")
    shaped, baseline = rows["shaped"], rows["ppo_state_four_tasks"]
    assert float(shaped["budget_start_steps"]) == 1000 and float(shaped["budget_steps"]) == 4000
    # AUC, mean tasks completed over 1000–4000 (trapezoids ÷ 3000): seed 0 (1 + 3 + 4) / 3,
    # seed 1 (2.5 + 3.75 + 3.75) / 3, seed 2 (0.5 + 1.5 + 3) / 3, seed 3 0.5 / 3.
    # summary.csv holds 6 significant digits.
    aucs = [8 / 3, 10 / 3, 5 / 3, 1 / 6]
    assert float(shaped["auc_iqm"]) == pytest.approx((5 / 3 + 8 / 3) / 2, rel=1e-5)  # middle two
    assert float(shaped["auc_mean"]) == pytest.approx(sum(aucs) / 4, rel=1e-5)
    assert float(shaped["auc_low"]) <= float(shaped["auc_iqm"]) <= float(shaped["auc_high"])
    assert float(baseline["auc_mean"]) == pytest.approx((4.25 / 3 + 1.0) / 2, rel=1e-5)
    # First step with all four done: 3000, 2000, 4000, never (censored at 4000).
    assert (shaped["threshold"], shaped["reached"], baseline["reached"]) == ("4.0", "3/4", "0/2")
    assert float(shaped["steps_to_threshold_iqm"]) == 3500
    assert float(shaped["steps_to_threshold_mean"]) == 3250
    # The final value's columns name the metric: tasks, not a success rate.
    final = [key for key in shaped if key.startswith("final_")]
    assert final == [f"final_sparse_return_{part}" for part in ("iqm", "low", "high", "mean")]
    assert float(shaped["final_sparse_return_iqm"]) == 4
    assert float(shaped["final_sparse_return_mean"]) == 3.25
    assert not any("success" in key for key in shaped)
    # AUCs 8/3, 10/3, 5/3, 1/6 against 1.42, 1.0: 6 of 8 pairs.
    assert float(shaped["p_improvement_vs_ppo_state_four_tasks"]) == pytest.approx(6 / 8)

    def cells(line):
        return [cell.strip() for cell in line.strip("|").split("|")]

    summary = (out / "summary.md").read_text()
    header = cells(summary.splitlines()[0])
    assert header[2:4] == ["reached 4", "steps to 4, IQM [95% CI]"]
    assert "final sparse return, IQM [95% CI]" in header and "success" not in summary
    assert "Sparse return: tasks completed per evaluation episode (sparse return)." in summary
    assert "AUC (mean sparse return) and final sparse return are taken over it" in summary
    per_run = (out / "per_run.md").read_text().splitlines()
    assert cells(per_run[0])[2:6] == [
        "first ≥ 4",
        "AUC",
        "final sparse return",
        "max sparse return",
    ]
    assert ["shaped", "seed1", "2000", "3.333", "4.00", "4.00"] in [
        cells(line)[:6] for line in per_run[2:8]
    ]

    # The axis holds the 4 tasks; a success rate's stays [0, 1].
    variants: dict = {}
    for variant, name, source in find_runs([tmp_path / "csvs"]):
        variants.setdefault(variant, []).append(load_run(variant, name, source))
    for metric, threshold, (low, high) in [
        ("sparse_return", 4, (-0.12, 4.12)),
        ("success_rate", 0.9, (-0.03, 1.03)),
    ]:
        for run in (run for runs in variants.values() for run in runs):
            run.metric = metric
        figure = learning_curves_figure(variants, threshold, 4000, 20, metric)
        try:
            axis = figure.axes[0]
            assert axis.get_ylim() == pytest.approx((low, high))
            label = "tasks completed per evaluation episode (sparse return)"
            assert (axis.get_ylabel() == label) == (metric == "sparse_return")
        finally:
            plt.close(figure)

    # The same runs by success (all four done): the threshold 4 is refused, named.
    capsys.readouterr()
    assert cli_main(["compare", *args, "--threshold", "4", *FAST]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --threshold 4: a success rate") and "Traceback" not in err
    assert "--metric sparse_return" in err


def test_importing_compare_does_not_import_torch():
    # Comparing curves needs no torch; its fingerprint and TensorBoard-export modules
    # (which import it) are imported where compare uses them.
    code = "import src.study.compare, sys; assert 'torch' not in sys.modules, 'torch imported'"
    subprocess.run([sys.executable, "-c", code], cwd=REPO, check=True, timeout=120)


# The exact bootstrap (src/study/stats.py): every distinct resample, weighted.


def _brute_force_bounds(statistics):
    """The 2.5 % and 97.5 % quantiles of equally likely draws, by the module's definition
    (the least value whose distribution function reaches q)."""
    import math

    import numpy as np

    ordered = np.sort(statistics)
    count = len(ordered)
    return ordered[math.ceil(count / 40) - 1], ordered[math.ceil(count * 39 / 40) - 1]


@pytest.mark.parametrize(
    "values", [[0.3, 0.3, 0.9], [0.1, 0.5, 0.5, 0.2], [0.0, 0.0, 0.2, 0.7, 0.1]]
)
def test_the_exact_iqm_interval_is_that_of_every_ordered_resample(values):
    import itertools

    import numpy as np
    from scipy.stats import trim_mean

    from src.study import stats

    values = np.array(values)
    n = len(values)
    # Every one of the n^n ordered resamples, each equally likely: what the weights stand for.
    drawn = [trim_mean(values[list(i)], 0.25) for i in itertools.product(range(n), repeat=n)]
    interval = stats.iqm_interval(values)
    assert (interval.low, interval.high) == pytest.approx(_brute_force_bounds(drawn))
    assert interval.point == pytest.approx(trim_mean(values, 0.25))
    assert (interval.method, interval.resamples, interval.mc_se) == (
        "exact",
        math.comb(2 * n - 1, n),
        0,
    )


def test_the_exact_p_interval_is_that_of_every_pair_of_ordered_resamples():
    import itertools

    import numpy as np
    from rliable import metrics

    from src.study import stats

    x, y = np.array([0.1, 0.5, 0.5, 0.9]), np.array([0.5, 0.2, 0.7])
    drawn = [
        stats.probability_of_improvement(x[list(i)], y[list(j)])
        for i in itertools.product(range(4), repeat=4)
        for j in itertools.product(range(3), repeat=3)
    ]
    interval = stats.improvement_interval(x, y)
    assert (interval.low, interval.high) == pytest.approx(_brute_force_bounds(drawn))
    # P is rliable's, ties counting half.
    assert interval.point == pytest.approx(
        metrics.probability_of_improvement(x[:, None], y[:, None])
    )
    assert interval.resamples == 35 * 10


def test_where_the_distribution_reaches_a_quantile_exactly_the_bound_is_the_midpoint():
    import numpy as np

    from src.study import stats

    # F(0) = 1/40 and F(1) = 39/40 exactly: the percentile of many resamples falls on
    # either side half the time, and the bound is their mean.
    assert stats._weighted_quantiles(np.array([0.0, 1.0, 2.0]), np.array([1, 38, 1])) == (0.5, 1.5)
    assert stats._weighted_quantiles(np.array([0.0, 1.0, 2.0]), np.array([2, 37, 1])) == (0.0, 1.5)
    assert stats._weighted_quantiles(np.array([0.0, 1.0, 2.0]), np.array([3, 37, 1])) == (0.0, 1.0)


# rliable hands arch its RandomState through a keyword that arch has deprecated.
@pytest.mark.filterwarnings("ignore:random_state is deprecated:FutureWarning")
def test_the_exact_interval_is_what_rliables_resamples_converge_to():
    import numpy as np
    from rliable import library, metrics

    from src.study import stats

    values = np.array([0.05, 0.31, 0.62, 0.44, 0.9])
    exact = stats.iqm_interval(values)
    _, intervals = library.get_interval_estimates(
        {"x": values[:, None]},
        lambda scores: np.array([metrics.aggregate_iqm(scores)]),
        reps=20000,
        random_state=np.random.RandomState(0),
    )
    assert intervals["x"][:, 0] == pytest.approx([exact.low, exact.high], abs=0.01)


# The four-task study's H1 (shaped against state, tasks completed, AUC over 32,768–294,912):
# rliable's 2,000 resamples gave an upper bound of 0.52 at bootstrap seed 0 and 0.48 at
# seeds 1, 2 and 5; the exact bound is 0.50.
FOUR_TASKS_RUNS = REPO / "results" / "four_tasks" / "runs"


def _four_task_h1(seed: int) -> dict:
    from src.study.compare import common_budget, find_runs, load_run, run_scores
    from src.study.summary import Baseline, summarise

    variants: dict = {}
    for variant, name, source in find_runs([FOUR_TASKS_RUNS]):
        run = load_run(variant, name, source)
        run.metric = "sparse_return"
        variants.setdefault(variant, []).append(run)
    budget = common_budget([run for runs in variants.values() for run in runs])
    state = run_scores(variants["ppo_state_four_tasks"], 4, budget)["auc"]
    baseline = Baseline("ppo_state_four_tasks", state)
    shaped = variants["ppo_dreamer_shaped_four_tasks"]
    return summarise("shaped", shaped, 4, budget, baseline, 2000, seed)


def test_the_four_task_h1_bound_is_one_answer_at_every_bootstrap_seed(monkeypatch):
    from src.study import stats

    key = "p_improvement_vs_ppo_state_four_tasks"
    rows = [_four_task_h1(seed) for seed in range(5)]
    assert {(row[key], row[f"{key}_low"], row[f"{key}_high"]) for row in rows} == {(0.18, 0.0, 0.5)}
    assert {row["bootstrap"] for row in rows} == {"exact"}
    # Monte Carlo where it cannot enumerate: resamples enough for a standard error below
    # 0.005 land on the same bound at every seed.
    monkeypatch.setattr(stats, "EXACT_RESAMPLES", 0)
    rows = [_four_task_h1(seed) for seed in range(5)]
    assert {row[f"{key}_high"] for row in rows} == {0.5}
    assert all(row["bootstrap"] == "monte carlo" for row in rows)
    assert all(0 < row["bootstrap_mc_se"] < 0.005 for row in rows)
    assert all(row["bootstrap_resamples"] > 2000 for row in rows)


def _constant_runs(root, variants):
    """Per-run CSVs whose success is one value throughout, so each run's AUC is that
    value: variant → [(success, rollout success) per seed]."""
    csvs = {
        variant: {
            seed: [(step, value, value, 280, step / 100, rollout) for step in STEPS]
            for seed, (value, rollout) in enumerate(seeds)
        }
        for variant, seeds in variants.items()
    }
    _write_run_csvs(root, csvs)


def test_compare_prints_the_verdict_of_the_studys_rule(tmp_path, capsys):
    _constant_runs(
        tmp_path / "csvs",
        {
            "base": [(0.2, 0.5), (0.3, 0.5), (0.4, 0.5)],
            "good": [(0.6, 0.1), (0.7, 0.1), (0.8, 0.1)],  # above on evaluations, below on rollouts
            "bad": [(0.0, 0.5), (0.05, 0.5), (0.1, 0.5)],
            "either": [(0.1, 0.5), (0.35, 0.5), (0.9, 0.5)],
        },
    )
    args = [str(tmp_path / "csvs"), "--baseline", "base", *FAST]
    rule = ["--helps_above", "0.5", "--hurts_below", "0.5"]

    def verdicts(out):
        return {
            variant: row["verdict_vs_base"] for variant, row in _rows(out / "summary.csv").items()
        }

    out = tmp_path / "plain"
    assert main([*args, "--out", str(out)]) == 0
    assert "verdict_vs_base" not in next(iter(_rows(out / "summary.csv").values()))
    assert "verdict" not in (out / "summary.md").read_text().splitlines()[0]

    out = tmp_path / "ruled"
    assert main([*args, "--out", str(out), *rule, "--exploratory", "either"]) == 0
    printed = capsys.readouterr().out
    assert verdicts(out) == {
        "base": "baseline",
        "good": "helps",
        "bad": "hurts",
        "either": "no evidence either way (exploratory)",
    }
    rows = _rows(out / "summary.csv")
    assert (
        rows["good"]["p_improvement_vs_base_low"],
        rows["bad"]["p_improvement_vs_base_high"],
    ) == ("1.0", "0.0")
    assert all(
        row["bootstrap"] == "exact" and row["bootstrap_mc_se"] == "0.0" for row in rows.values()
    )
    for text in ((out / "summary.md").read_text(), printed):
        assert "| helps " in text and "| hurts " in text
        assert "Verdict, by the study's rule: helps when the lower bound of P(AUC > base)" in text
        assert "intervals: 95 % stratified bootstrap, exact" in text

    # The shaping study's rule: helps also needs the training rollouts to point the same way.
    out = tmp_path / "confirmed"
    assert main([*args, "--out", str(out), *rule, "--confirm_metric", "rollout_success_rate"]) == 0
    assert verdicts(out)["good"] == "no evidence either way"
    assert (
        float(_rows(out / "summary.csv")["good"]["p_improvement_vs_base_rollout_success_rate"]) == 0
    )
    assert verdicts(out)["bad"] == "hurts"

    capsys.readouterr()
    assert (
        cli_main(["compare", *args, "--out", str(tmp_path / "half"), "--helps_above", "0.5"]) == 2
    )
    assert "needs both --helps_above and --hurts_below" in capsys.readouterr().err
    refused = ["--helps_above", "0.4", "--hurts_below", "0.6"]
    assert cli_main(["compare", *args, "--out", str(tmp_path / "both"), *refused]) == 2
    assert "could both help and hurt" in capsys.readouterr().err


def test_exploratory_names_that_swallow_the_runs_or_name_no_run_are_said(tmp_path, capsys):
    _constant_runs(
        tmp_path / "csvs",
        {"base": [(0.2, 0.5), (0.3, 0.5)], "good": [(0.6, 0.5), (0.7, 0.5)]},
    )
    rule = ["--helps_above", "0.5", "--hurts_below", "0.5", "--baseline", "base", *FAST]
    # nargs="+" takes the run folder as a third name: the error says where it went.
    swallowed = ["compare", *rule, "--exploratory", "good", "base", str(tmp_path / "csvs")]
    assert cli_main(swallowed) == 2
    err = capsys.readouterr().err
    assert f"--exploratory took {tmp_path / 'csvs'} as a variant's name" in err
    assert "put --exploratory after the run paths" in err and "Traceback" not in err
    assert cli_main(["compare", *rule]) == 2
    assert "no runs given" in capsys.readouterr().err
    # After the runs it reads; a name no run has (a typo, an arm not run yet) is said.
    out = tmp_path / "out"
    args = [str(tmp_path / "csvs"), "--out", str(out), *rule, "--exploratory", "good", "gdoo"]
    assert main(args) == 0
    printed = capsys.readouterr().err
    assert "note: --exploratory names gdoo, not among the compared runs" in printed
    assert _rows(out / "summary.csv")["good"]["verdict_vs_base"].endswith("(exploratory)")
    # A baseline no run has drops P(improvement), said with or without a rule.
    plain = [str(tmp_path / "csvs"), "--out", str(tmp_path / "nobase"), "--baseline", "bsae"]
    assert main([*plain, *FAST]) == 0
    assert (
        "note: no P(improvement): the baseline bsae is not among the runs (base, good); "
        "pass --baseline with one of them"
    ) in capsys.readouterr().err


def test_a_bound_within_001_of_its_threshold_is_borderline():
    from src.study.stats import Interval, VerdictRule, verdict

    rule = VerdictRule(0.5, 0.5)
    assert verdict(rule, Interval(0.7, 0.505, 0.9, "exact", 1)) == (
        "helps",
        ["lower bound 0.505 within 0.01 of 0.5"],
    )
    assert verdict(rule, Interval(0.2, 0.0, 0.49, "exact", 1))[0] == "hurts"
    assert verdict(rule, Interval(0.2, 0.0, 0.5, "exact", 1)) == (
        "no evidence either way",
        ["upper bound 0.500 within 0.01 of 0.5"],
    )
    assert verdict(rule, Interval(0.5, 0.2, 0.8, "exact", 1)) == ("no evidence either way", [])


@pytest.mark.slow
def test_compare_on_the_four_task_study_prints_its_exact_h1_and_a_borderline_verdict(tmp_path):
    out = tmp_path / "h1"
    args = [
        str(FOUR_TASKS_RUNS / "ppo_state_four_tasks"),
        str(FOUR_TASKS_RUNS / "ppo_dreamer_shaped_four_tasks"),
        "--out", str(out), "--baseline", "ppo_state_four_tasks", "--metric", "sparse_return",
        "--threshold", "4", "--helps_above", "0.5", "--hurts_below", "0.5",
    ]  # fmt: skip
    completed = subprocess.run(
        [sys.executable, "-m", "src.cli", "compare", *args],
        cwd=REPO, capture_output=True, text=True, timeout=600, check=True,
    )  # fmt: skip
    lines = completed.stdout.splitlines()
    (line,) = [line for line in lines if line.startswith("| ppo_dreamer_shaped")]
    cells = [cell.strip() for cell in line.strip("|").split("|")]
    assert cells[-2:] == ["0.18 [0.00, 0.50]", "no evidence either way (borderline)"]
    note = "Borderline: ppo_dreamer_shaped_four_tasks, upper bound 0.500 within 0.01 of 0.5."
    assert note in completed.stdout


def test_compare_takes_a_given_budget_within_the_runs_evaluations(runs, tmp_path):
    from src.study.compare import compare

    # The runs' own common budget is 1000–3000; a study's one budget may be shorter.
    compare([runs], tmp_path / "given", baseline="slow", reps=200, budget=(1000.0, 2000.0))
    rows = _rows(tmp_path / "given" / "summary.csv")
    assert {(r["budget_start_steps"], r["budget_steps"]) for r in rows.values()} == {
        ("1000.0", "2000.0")
    }
    for wrong in ((1000.0, 4000.0), (0.0, 2000.0), (3000.0, 1000.0), (2000.0, 2000.0)):
        with pytest.raises(ValueError, match="not a range within these runs' common evaluations"):
            compare([runs], tmp_path / "wrong", baseline="slow", reps=200, budget=wrong)
    # The command's --budget is the same budget (a study's, read again by hand).
    out = tmp_path / "cli"
    assert main([str(runs), "--out", str(out), "--baseline", "slow", "--budget", "1000", "2000",
                 *FAST]) == 0  # fmt: skip
    assert _rows(out / "summary.csv") == rows


def test_a_compare_into_an_earlier_out_names_the_per_run_csvs_it_left_there(tmp_path, capsys):
    """They are kept (a study's results folder holds its only copy of them), but a later
    compare of that folder would read them too: said on stderr."""
    _write_run_csvs(tmp_path / "csvs")
    out = tmp_path / "out"
    assert main([str(tmp_path / "csvs"), "--out", str(out), "--baseline", "slow", *FAST]) == 0
    assert "also holds" not in capsys.readouterr().err
    only_fast = [str(tmp_path / "csvs" / "fast"), "--out", str(out), "--baseline", "fast"]
    assert main([*only_fast, *FAST, "--overwrite"]) == 0
    assert "also holds slow/seed0.csv, not compared now" in capsys.readouterr().err
    assert (out / "runs" / "slow" / "seed0.csv").is_file()


def test_a_compare_into_an_earlier_comparison_is_refused_without_overwrite(tmp_path, capsys):
    """The earlier tables are the only copy of that comparison: replacing them takes
    --overwrite, and the refusal comes before anything is written."""
    _write_run_csvs(tmp_path / "csvs")
    out = tmp_path / "out"
    first = [str(tmp_path / "csvs"), "--out", str(out), "--baseline", "slow", *FAST]
    assert cli_main(["compare", *first]) == 0
    before = {path: path.read_bytes() for path in out.rglob("*") if path.is_file()}
    capsys.readouterr()
    only_fast = [str(tmp_path / "csvs" / "fast"), "--out", str(out), "--baseline", "fast"]
    assert cli_main(["compare", *only_fast, *FAST]) == 2
    err = capsys.readouterr().err
    assert "holds an earlier comparison (summary.md, summary.csv, learning_curves.png" in err
    assert "pass --overwrite" in err and "Traceback" not in err
    assert {path: path.read_bytes() for path in out.rglob("*") if path.is_file()} == before
    assert cli_main(["compare", *only_fast, *FAST, "--overwrite"]) == 0
    assert "| fast" in (out / "summary.md").read_text()
    assert "| slow" not in (out / "summary.md").read_text()
