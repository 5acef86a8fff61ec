"""scripts/analysis/early_success.py: the README's early-success table from a study's CSVs."""

import csv
import json
import sys
from pathlib import Path

import pytest
from conftest import load_analysis_script


def _script():
    return load_analysis_script("early_success")


def _write_run(results: Path, variant: str, seed: int, rollout: list[float]) -> None:
    path = results / "runs" / variant / f"seed{seed}.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    columns = ["step", "success_rate", "sparse_return", "episode_length", "wall_clock_s"]
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow([*columns, "rollout_success_rate"])
        for index, value in enumerate(rollout):
            writer.writerow([16 * (index + 1), 0.0, 0.0, 280.0, 1.0, value])


def test_the_table_sorts_runs_by_early_success_and_counts_who_learned(
    tmp_path, monkeypatch, capsys
):
    _write_run(tmp_path, "a", 0, [0.3, 0.9, 0.5])  # early, learned
    _write_run(tmp_path, "a", 1, [0.0, 0.05, 0.02])  # never
    _write_run(tmp_path, "b", 0, [0.01, 0.4, 0.1])  # late, learned at the threshold
    monkeypatch.setattr(sys, "argv", ["early_success.py", "--results", str(tmp_path)])
    _script().main()
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert [(r["variant"], r["seed"]) for r in report["runs"]] == [("a", 1), ("b", 0), ("a", 0)]
    assert [r["learned"] for r in report["runs"]] == [False, True, True]
    assert [(r["early"], r["highest"], r["last"]) for r in report["runs"]][2] == (0.3, 0.9, 0.5)
    assert report["variants"] == [
        {"variant": "a", "learned": 1, "runs": 2},
        {"variant": "b", "learned": 1, "runs": 1},
    ]


def test_a_folder_without_runs_is_a_one_line_error(tmp_path, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["early_success.py", "--results", str(tmp_path)])
    with pytest.raises(ValueError, match="does not exist; pass --results"):
        _script().main()


def test_a_damaged_csv_is_a_one_line_error_naming_it(tmp_path, monkeypatch):
    _write_run(tmp_path, "a", 0, [0.3])
    path = tmp_path / "runs" / "a" / "seed0.csv"
    path.write_text(path.read_text().replace("0.3", "n/a"))
    monkeypatch.setattr(sys, "argv", ["early_success.py", "--results", str(tmp_path)])
    with pytest.raises(ValueError, match="seed0.csv is not a per-run CSV"):
        _script().main()


def test_only_per_run_csvs_are_read_and_bad_ones_or_bad_thresholds_are_named(
    tmp_path, monkeypatch, capsys
):
    _write_run(tmp_path, "a", 0, [0.3, 0.5])
    (tmp_path / "runs" / "a" / "seedA.csv").write_text("not a run\n")  # not seed<k>.csv
    monkeypatch.setattr(sys, "argv", ["early_success.py", "--results", str(tmp_path)])
    _script().main()
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert [(r["variant"], r["seed"]) for r in report["runs"]] == [("a", 0)]
    for learned in ("0.0", "nan", "1.5"):
        argv = ["early_success.py", "--results", str(tmp_path), "--learned", learned]
        monkeypatch.setattr(sys, "argv", argv)
        with pytest.raises(ValueError, match=rf"--learned {learned}: a success rate, in \(0, 1\]"):
            _script().main()
    path = tmp_path / "runs" / "a" / "seed0.csv"
    path.write_text(path.read_text().splitlines()[0] + "\n")
    monkeypatch.setattr(sys, "argv", ["early_success.py", "--results", str(tmp_path)])
    with pytest.raises(ValueError, match="seed0.csv holds no evaluation rows"):
        _script().main()
    # A first evaluation before any training episode ended has no rollout success: the
    # early figure is the first there is.
    _write_run(tmp_path, "a", 0, [float("nan"), 0.2, 0.5])
    _script().main()
    (row,) = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["runs"]
    assert (row["early_step"], row["early"], row["highest"], row["last"]) == (32.0, 0.2, 0.5, 0.5)
