"""``replicate``: rerun a study's committed run from its recorded config, compare its
evaluations row for row, and say whether the code is the run's."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
from pathlib import Path

import pytest

from src import cli
from src.rl.train import main as rl_main
from src.study import replicate, sweep

REPO = Path(__file__).resolve().parents[1]
SMOKE = REPO / "configs" / "sweeps" / "smoke.yaml"
# A commit Figure 4's ppo_state seed 4 trained from (results/figure4/commit.txt).
OLD_COMMIT = "bbc5efcf55150768ad268e6f3e4cea0af0dfee6a"


@pytest.fixture
def study(tmp_path, monkeypatch):
    """A one-run study as a sweep leaves it: the smoke sweep's seed 0 (32 env steps,
    evaluated at 16 and 32), trained as its trial would be, its results written."""
    args = [
        "--config", str(SMOKE),
        "--variants", json.dumps([{"config": str(REPO / "configs/rl/ppo_state.yaml"),
                                   "seeds": [0]}]),
        "--output_root", str(tmp_path / "runs"),
        "--results_dir", str(tmp_path / "results"),
    ]  # fmt: skip
    config = sweep.parse(args)[0]
    (trial,) = sweep.plan(config)
    assert rl_main(trial.argv) == 0
    monkeypatch.setattr(sweep, "run_on_ray", lambda *_: pytest.fail("Ray started"))
    assert sweep.main(args) == 0
    results = tmp_path / "results" / "smoke"
    assert (results / "runs" / "ppo_state" / "seed0.fingerprint.json").is_file()
    return results


def _replicate(capsys, *argv: str) -> tuple[int, dict, str]:
    code = cli.main(["replicate", *argv])
    out = capsys.readouterr().out
    return code, json.loads(out.strip().splitlines()[-1]), out


def _set_cell(path: Path, step: int, column: str, value: str) -> None:
    with path.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    (row,) = [row for row in rows if int(row["step"]) == step]
    row[column] = value
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def test_a_just_finished_run_replicates_row_for_row(study, capsys):
    committed = study / "runs" / "ppo_state" / "seed0.csv"
    code, summary, out = _replicate(capsys, str(committed), "--steps", "32")
    assert code == 0
    assert summary["match"] is True and summary["first_difference"] is None
    assert summary["rows_compared"] == 2
    assert summary["columns"] == [
        "success_rate", "sparse_return", "episode_length", "rollout_success_rate"
    ]  # fmt: skip
    assert summary["code"]["basis"] == "fingerprint" and summary["code"]["same"] is True
    assert "the evaluations match row for row (the same code as the run's)" in out
    rerun_dir = Path(summary["rerun_dir"])
    assert rerun_dir == study.parents[1] / "runs" / "replicate" / "smoke" / "ppo_state_seed0"
    with (rerun_dir / replicate.RERUN_CSV).open() as rerun, committed.open() as original:
        rows = [list(csv.DictReader(handle)) for handle in (rerun, original)]
    for row in (*rows[0], *rows[1]):
        row.pop("wall_clock_s")
    assert rows[0] == rows[1]  # the CSV a sweep would commit, less the clock

    # To an earlier step: the rows up to it; the rerun before is replaced.
    code, summary, _ = _replicate(capsys, str(committed), "--steps", "16")
    assert (code, summary["match"], summary["rows_compared"]) == (0, True, 1)

    # Elsewhere than the sweep's output_root: under --output_root, the same folders.
    elsewhere = study.parents[1] / "elsewhere"
    argv = [str(committed), "--steps", "16", "--output_root", str(elsewhere)]
    code, summary, _ = _replicate(capsys, *argv)
    assert (code, summary["match"]) == (0, True)
    assert summary["rerun_dir"] == str(elsewhere / "replicate" / "smoke" / "ppo_state_seed0")


def test_a_failed_rerun_gives_the_earlier_one_back(study, capsys, monkeypatch):
    from src.rl import train

    committed = study / "runs" / "ppo_state" / "seed0.csv"
    code, summary, _ = _replicate(capsys, str(committed), "--steps", "32")
    rerun_dir = Path(summary["rerun_dir"])
    kept = (rerun_dir / replicate.RERUN_CSV).read_text()

    def fails(argv):
        print("training went wrong")
        return 2

    def raises(argv):
        raise ValueError("Invalid learning rate: -1.0")

    failed = rerun_dir.with_name(rerun_dir.name + ".failed")

    def check_given_back(captured) -> None:
        assert f"the earlier rerun in {rerun_dir} is kept" in captured.out
        assert (rerun_dir / replicate.RERUN_CSV).read_text() == kept
        assert (failed / "rl.log").is_file() and not (failed / replicate.RERUN_CSV).exists()

    # rl's own failure: status 1, the log named where it now is.
    monkeypatch.setattr(train, "main", fails)
    assert cli.main(["replicate", str(committed), "--steps", "32"]) == 1
    captured = capsys.readouterr()
    assert f"its output is in {failed / 'rl.log'}" in captured.err
    check_given_back(captured)
    # An error raised inside it (here not the project's, so it keeps its traceback).
    monkeypatch.setattr(train, "main", raises)
    with pytest.raises(ValueError, match="Invalid learning rate"):
        cli.main(["replicate", str(committed), "--steps", "32"])
    check_given_back(capsys.readouterr())

    # Killed mid-rerun: the next replicate gives the earlier rerun back before it starts.
    monkeypatch.setattr(train, "main", fails)
    rerun_dir.rename(rerun_dir.with_name(rerun_dir.name + ".previous"))
    rerun_dir.mkdir()
    (rerun_dir / "rl.log").write_text("killed\n")
    assert cli.main(["replicate", str(committed), "--steps", "32"]) == 1
    capsys.readouterr()
    assert (rerun_dir / replicate.RERUN_CSV).read_text() == kept


def test_a_tampered_value_and_changed_code_are_named(study, capsys):
    committed = study / "runs" / "ppo_state" / "seed0.csv"
    _set_cell(committed, 32, "sparse_return", "0.5")
    recorded = committed.with_name("seed0.fingerprint.json")
    data = json.loads(recorded.read_text())
    (parts,) = data["fingerprints"].values()
    parts["source"]["src/rl/train.py"] = "0" * 64
    recorded.write_text(json.dumps(data))

    code, summary, out = _replicate(capsys, str(committed), "--steps", "32")
    assert code == 0 and summary["match"] is False
    difference = summary["first_difference"]
    assert (difference["step"], difference["column"], difference["committed"]) == (
        32, "sparse_return", 0.5
    )  # fmt: skip
    assert difference["rerun"] != 0.5
    assert summary["code"]["same"] is False
    assert any("source (src/rl/train.py changed)" in d for d in summary["code"]["differences"])
    assert "first difference at step 32, sparse_return: committed 0.5" in out
    assert "the current code differs from the run's, so a mismatch is expected" in out
    assert "| 32   |" in out and "0.5 ≠ " in out


def test_a_run_without_fingerprint_is_checked_from_git(study, capsys):
    if subprocess.run(["git", "-C", str(REPO), "cat-file", "-e", OLD_COMMIT]).returncode:
        pytest.skip("needs the repository's history")
    committed = study / "runs" / "ppo_state" / "seed0.csv"
    committed.with_name("seed0.fingerprint.json").unlink()
    (study / "commit.txt").write_text(
        f"ppo_state/seed0 {OLD_COMMIT} then {'a' * 40} (with uncommitted changes) from step 16\n"
    )
    run = replicate.find_committed_run(committed)
    code = replicate.code_by_git(run, [], 32)
    assert code["same"] is False and code["resumed_at"] == [16]
    assert any(d.startswith("bbc5efc → HEAD: ") and "src/rl/train.py" in d
               for d in code["differences"])  # fmt: skip
    assert "aaaaaaa had uncommitted changes: git lacks its code" in code["unknown"]
    # Starts at or after the steps rerun did not train the rows compared.
    assert replicate.code_by_git(run, [], 16)["resumed_at"] == []


def test_user_errors_exit_2_before_anything_runs(study, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(replicate, "rerun", lambda *_: pytest.fail("the rerun started"))
    committed = study / "runs" / "ppo_state" / "seed0.csv"
    other_study = tmp_path / "elsewhere" / "runs" / "ppo_state"
    other_study.mkdir(parents=True)
    shutil.copy(committed, other_study / "seed0.csv")
    shutil.copy(committed, committed.with_name("seed7.csv"))
    shutil.copy(committed, tmp_path / "seed0.csv")
    (tmp_path / "a_file").write_text("")
    cases = [
        ([str(committed.with_name("seed3.csv")), "--steps", "16"], "does not exist"),
        ([str(committed), "--steps", "48"], "ends at step 32: --steps must be at most 32"),
        ([str(committed), "--steps", "8"], "no evaluation before step 16"),
        ([str(committed), "--steps", "0"], "--steps must be positive"),
        ([str(other_study / "seed0.csv"), "--steps", "16"], "is not the results of a sweep"),
        ([str(committed.with_name("seed7.csv")), "--steps", "16"], "runs no ppo_state seed 7"),
        ([str(tmp_path / "seed0.csv"), "--steps", "16"], "is not a study's per-run CSV"),
        (
            [str(committed), "--steps", "16", "--output_root", str(tmp_path / "a_file" / "x")],
            f"--output_root {tmp_path / 'a_file' / 'x'}: {tmp_path / 'a_file'} is a file",
        ),
    ]
    for argv, message in cases:
        assert cli.main(["replicate", *argv]) == 2, argv
        assert message in capsys.readouterr().err, argv
    assert not (study.parents[1] / "runs" / "replicate").exists()
