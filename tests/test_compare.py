"""``compare`` on synthetic TensorBoard runs with known curves."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
from torch.utils.tensorboard import SummaryWriter

from src.rl.compare import align, bootstrap_band, main

# variant -> seed -> success at env steps 1000, 2000, 3000, 4000
CURVES = {
    "fast": {0: [0.0, 0.5, 1.0, 1.0], 1: [0.0, 0.0, 0.96, 1.0], 2: [0.2, 0.95, 0.9, 1.0]},
    "slow": {0: [0.0, 0.0, 0.0, 0.4], 1: [0.0, 0.1, 0.2, 0.5]},
}
STEPS = [1000, 2000, 3000, 4000]


def _write_run(run_dir, values, seconds_per_step=0.01, steps=STEPS):
    writer = SummaryWriter(str(run_dir))
    for step, value in zip(steps, values, strict=True):
        writer.add_scalar("eval/success_rate", value, step)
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


def test_compare_gives_known_thresholds_and_writes_files(runs, tmp_path, capsys):
    out = tmp_path / "results"
    assert main([str(runs), "--out", str(out)]) == 0
    last_line = capsys.readouterr().out.strip().splitlines()[-1]
    written = [out / "learning_curves.png", out / "summary.md", out / "summary.csv"]
    assert last_line == "wrote " + " ".join(str(path) for path in written)
    assert (out / "learning_curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "| fast " in (out / "summary.md").read_text()

    rows = _rows(out / "summary.csv")
    fast, slow = rows["fast"], rows["slow"]
    # First step ≥ 0.95: seed 0 at 3000, seed 1 at 3000 (0.96), seed 2 at 2000 (0.95).
    assert (fast["seeds"], fast["reached"]) == ("3", "3/3")
    assert float(fast["steps_to_threshold"]) == 3000
    assert (float(fast["steps_to_threshold_min"]), float(fast["steps_to_threshold_max"])) == (
        2000,
        3000,
    )
    assert float(fast["final_success"]) == pytest.approx(1.0)
    assert float(fast["wall_clock_s_per_100k"]) == pytest.approx(1000)
    assert slow["reached"] == "0/2" and math.isnan(float(slow["steps_to_threshold"]))
    assert float(slow["final_success"]) == pytest.approx(0.45)
    # Seed 0 of "slow": trapezoids 0 + 0 + 0.2 over 3000 steps.
    expected_auc = np.mean([0.2 * 1000 / 3000, (0.05 + 0.15 + 0.35) * 1000 / 3000])
    assert float(slow["auc"]) == pytest.approx(expected_auc, rel=1e-5)
    assert float(slow["wall_clock_s_per_100k"]) == pytest.approx(2000)


def test_threshold_is_an_option(runs, tmp_path):
    out = tmp_path / "results"
    assert main([str(runs / "slow"), "--out", str(out), "--threshold", "0.4"]) == 0
    rows = _rows(out / "summary.csv")
    assert list(rows) == ["slow"]
    assert rows["slow"]["reached"] == "2/2"
    assert float(rows["slow"]["steps_to_threshold_min"]) == 4000


def test_a_resumed_run_keeps_the_latest_value_of_a_repeated_step(tmp_path):
    run_dir = tmp_path / "runs" / "resumed" / "seed0"
    _write_run(run_dir, [0.0, 0.2], steps=[1000, 2000])
    # Killed after its 2000-step eval, resumed from the 1000-step checkpoint.
    _write_run(run_dir, [0.5, 1.0], steps=[2000, 3000])
    out = tmp_path / "results"
    assert main([str(tmp_path / "runs"), "--out", str(out), "--threshold", "0.5"]) == 0
    row = _rows(out / "summary.csv")["resumed"]
    assert float(row["steps_to_threshold"]) == 2000


def test_align_leaves_unevaluated_steps_empty_and_band_contains_mean():
    from src.rl.compare import Run

    short = Run(None, "v", np.array([0, 10]), np.array([0.0, 1.0]), math.nan)
    long = Run(None, "v", np.array([0, 20]), np.array([0.0, 0.5]), math.nan)
    steps, values = align([short, long])
    assert steps.tolist() == [0, 10, 20]
    assert values[0].tolist()[:2] == [0.0, 1.0] and math.isnan(values[0, 2])
    assert values[1].tolist() == [0.0, 0.25, 0.5]
    mean, low, high = bootstrap_band(values)
    assert mean.tolist() == [0.0, 0.625, 0.5]
    assert np.all(low <= mean) and np.all(mean <= high)


def test_no_runs_is_an_error(tmp_path, capsys):
    assert main([str(tmp_path), "--out", str(tmp_path / "results")]) == 1
    assert "no runs" in capsys.readouterr().err
