"""scripts/analysis/: the analyses behind figures the README and checkpoints/README.md
quote, run in small forms."""

from __future__ import annotations

import csv
import re
import shutil
import sys
from pathlib import Path

import pytest
from conftest import load_analysis_script


def _run(name: str, argv: list[str], monkeypatch, capsys) -> str:
    module = load_analysis_script(name)
    monkeypatch.setattr(sys, "argv", [f"{name}.py", *argv])
    module.main()
    return capsys.readouterr().out


def test_policy_action_stats_reads_the_shipped_agents_action_std(monkeypatch, capsys):
    out = _run("policy_action_stats", ["--steps", "2"], monkeypatch, capsys)
    rows = dict(re.findall(r"^\s*(.+?): \[.*\]\s+mean ([\d.]+)$", out, re.MULTILINE))
    assert set(rows) == {"std", "|mean action|", "sampled outside bounds"}
    # The std the policy's weights hold, state-independent: checkpoints/README.md's 1.28.
    assert float(rows["std"]) == pytest.approx(1.28, abs=0.005)


def test_exploration_success_replays_the_same_draws_and_episodes(monkeypatch, capsys):
    argv = ["--episodes", "1", "--variants", "ppo_state", "--seed", "5"]
    first = _run("exploration_success", argv, monkeypatch, capsys)
    line = re.fullmatch(
        r"ppo_state: success ([\d.]+) \((\d)/1\), mean episode length ([\d.]+)\n", first
    )
    assert line, first
    assert float(line[1]) == int(line[2]) and 1 <= float(line[3]) <= 280
    assert _run("exploration_success", argv, monkeypatch, capsys) == first


def test_onnx_same_dreams_compares_both_runtimes_on_the_shipped_models(monkeypatch, capsys):
    out = _run("onnx_same_dreams", ["--frames", "2"], monkeypatch, capsys)
    lines = re.findall(
        r"^(.+): graph within (\S+) of PyTorch; (\d+) of (\d+) dream pixels differ, "
        r"by at most (\d+) grey level\(s\)$",
        out,
        re.MULTILINE,
    )
    assert [line[0] for line in lines] == [
        "checkpoints/subgoal_cpu.safetensors",
        "checkpoints/subgoal_patch2_distill.safetensors",
    ]
    for _, graph, moved, total, most in lines:
        assert float(graph) <= 1e-4 and int(total) == 2 * 64 * 64
        assert int(most) <= 1 and int(moved) < 0.01 * int(total)


def test_ppo_update_stats_summarises_each_runs_training_statistics(tmp_path, capsys):
    import json

    from torch.utils.tensorboard import SummaryWriter

    def write_run(run_dir: Path, values: dict[int, float], start: int = 0) -> None:
        writer = SummaryWriter(str(run_dir), filename_suffix=f".{start}")
        for step, value in values.items():
            for tag in ("train/approx_kl", "train/clip_fraction", "train/std"):
                writer.add_scalar(tag, value, step)
        writer.close()

    root = tmp_path / "runs" / "study"
    write_run(root / "small" / "seed0", {100: 1.0, 200: 3.0})
    # Resumed after step 100: its step 200 logged again, and the latest value counts.
    write_run(root / "small" / "seed1", {100: 2.0, 200: 9.0}, start=0)
    write_run(root / "small" / "seed1", {200: 4.0}, start=1)
    write_run(root / "large" / "seed0", {100: 10.0, 200: 20.0})
    (root / "empty" / "seed0").mkdir(parents=True)  # no events: not a run
    module = load_analysis_script("ppo_update_stats")
    out = tmp_path / "updates.json"
    assert module.main([str(root), "--out", str(out)]) == 0
    printed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert printed == json.loads(out.read_text())
    small, large = printed["variants"]["small"], printed["variants"]["large"]
    assert small["runs"] == 2 and large["runs"] == 1
    assert small["approx_kl"] == {"min": 2.0, "median": 2.5, "max": 3.0}
    assert large["clip_fraction"] == {"min": 15.0, "median": 15.0, "max": 15.0}
    # From 3/4 of each run's last step (150) on: its last update alone.
    assert module.main([str(root), "--since", "0.75"]) == 0
    late = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["variants"]
    assert late["small"]["std"] == {"min": 3.0, "median": 3.5, "max": 4.0}

    assert module.main([str(root), "--since", "1"]) == 2
    assert "--since must be in [0, 1)" in capsys.readouterr().err
    assert module.main([str(root / "empty")]) == 2
    assert "no run under" in capsys.readouterr().err

    # Every run's row is in the JSON. A run still training (its last update before
    # --min_step) is left out; one whose directory is gone keeps its earlier row.
    assert [(row["variant"], row["run"]) for row in printed["runs"]] == [
        ("large", "seed0"), ("small", "seed0"), ("small", "seed1")
    ]  # fmt: skip
    write_run(root / "small" / "seed2", {100: 5.0})  # half-way
    shutil.rmtree(root / "large")
    argv = [str(root), "--min_step", "200", "--keep_from", str(out), "--out", str(out)]
    assert module.main(argv) == 0
    capsys.readouterr()
    again = json.loads(out.read_text())
    runs = {(row["variant"], row["run"]): row for row in again["runs"]}
    assert sorted(runs) == [("large", "seed0"), ("small", "seed0"), ("small", "seed1")]
    assert runs[("large", "seed0")]["kept_from"] == str(out)
    assert "kept_from" not in runs[("small", "seed0")]
    assert again["variants"]["large"]["approx_kl"]["median"] == 15.0
    # Rows made from another stretch of the runs do not mix.
    assert module.main([str(root), "--since", "0.5", "--keep_from", str(out)]) == 2
    assert "was made with --since 0.0" in capsys.readouterr().err
    # A --keep_from that is not there would drop every kept row: refused, unless it is
    # --out itself (the first pass of a file each pass adds to).
    typo = tmp_path / "ppo_updatse.json"
    assert module.main([str(root), "--keep_from", str(typo), "--out", str(out)]) == 2
    assert "ppo_updatse.json: no such file" in capsys.readouterr().err
    assert json.loads(out.read_text()) == again
    first = tmp_path / "first.json"
    assert module.main([str(root), "--keep_from", str(first), "--out", str(first)]) == 0
    capsys.readouterr()
    # One of an older format (no per-run rows) or another shape is named as such.
    older = tmp_path / "older.json"
    older.write_text(json.dumps({"since": 0.0, "variants": {}}))
    assert module.main([str(root), "--keep_from", str(older)]) == 2
    assert "holds no per-run rows" in capsys.readouterr().err
    older.write_text(json.dumps({"since": 0.0, "runs": [{"variant": "small"}]}))
    assert module.main([str(root), "--keep_from", str(older)]) == 2
    assert "its runs are not rows of" in capsys.readouterr().err
    # A bad --out is named before any event file is read.
    assert module.main([str(root), "--out", str(tmp_path)]) == 2
    assert "that is a directory" in capsys.readouterr().err


def test_median_run_picks_the_seed_of_median_auc_over_the_studys_common_budget(tmp_path, capsys):
    import json

    from src.study.compare import compare

    module = load_analysis_script("median_run")
    study = tmp_path / "results" / "study"
    runs = study / "runs"

    def write(variant, seed, values, steps=(10, 20, 30)):
        path = runs / variant / f"seed{seed}.csv"
        path.parent.mkdir(parents=True, exist_ok=True)
        rows = "".join(f"{s},{v},{s}\n" for s, v in zip(steps, values, strict=True))
        path.write_text("step,success_rate,wall_clock_s\n" + rows)

    def tables():
        # The study's tables as the sweep writes them: compare over its per-run CSVs.
        (study / "sweep.yaml").write_text(
            "metric: success_rate\nbaseline: base\ntotal_timesteps: 30\n"
        )
        compare([runs], study, baseline="base", reps=200, write_runs=False, overwrite=True)
        capsys.readouterr()

    def report(argv):
        assert module.main(argv) == 0
        lines = capsys.readouterr().out.strip().splitlines()
        rows = [[cell.strip() for cell in line.strip("|").split("|")] for line in lines[:-1]]
        aucs = {cells[0]: float(cells[1]) for cells in rows if cells[0].startswith("seed")}
        return json.loads(lines[-1]), aucs

    # AUCs over 10–20 (the baseline's runs end at 20, so that is the common budget):
    # seed0 0.25, seed1 0.75, seed2 0.5, seed3 0.0, seed4 1.0; past 20 the order differs.
    curves = [(0, 0.5, 1), (0.5, 1, 0), (0.5, 0.5, 0), (0, 0, 1), (1, 1, 0)]
    for seed, values in enumerate(curves):
        write("dream", seed, values)
    write("base", 0, (0, 0), steps=(10, 20))
    tables()
    runs_root = tmp_path / "runs" / "study"
    (runs_root / "dream" / "seed2").mkdir(parents=True)
    chosen, aucs = report([str(study), "dream", "--runs_root", str(runs_root)])
    assert (chosen["run"], chosen["auc"], chosen["budget"]) == ("seed2", 0.5, [10, 20])
    assert chosen["command"] == (
        f"python -m src.cli export_policy --policy {runs_root / 'dream' / 'seed2'} "
        "--out checkpoints/dream_study.zip"
    )
    assert chosen["replicate"] is None
    # Its run directory gone with the machine that trained it: the rerun that replicate
    # makes is shipped, from where replicate puts it (the sweep's output_root).
    shutil.rmtree(runs_root / "dream" / "seed2")
    (study / "sweep.yaml").write_text(
        "metric: success_rate\nbaseline: base\ntotal_timesteps: 30\noutput_root: elsewhere\n"
    )
    chosen, _ = report([str(study), "dream", "--runs_root", str(runs_root)])
    assert chosen["replicate"] == (
        f"python -m src.cli replicate {runs / 'dream' / 'seed2.csv'} --steps 30"
    )
    rerun = Path("elsewhere") / "replicate" / "study" / "dream_seed2"
    assert chosen["run_dir"] == str(rerun)
    assert chosen["command"] == (
        f"python -m src.cli export_policy --policy {rerun} --out checkpoints/dream_study.zip"
    )
    (study / "sweep.yaml").write_text("metric: success_rate\nbaseline: base\n")
    assert module.main([str(study), "dream", "--runs_root", str(runs_root)]) == 2
    assert "gives no total_timesteps (None), which a rerun" in capsys.readouterr().err
    # Its AUCs are per_run.md's, the table compare wrote.
    table = [
        [cell.strip() for cell in line.strip("|").split("|")]
        for line in (study / "per_run.md").read_text().splitlines()[2:]
        if line.startswith("| dream")
    ]
    assert {cells[1]: float(cells[3]) for cells in table} == aucs
    assert sorted(aucs.values()) == [0.0, 0.25, 0.5, 0.75, 1.0]
    # A seed not in the tables yet (held back while the study runs) is refused.
    write("dream", 5, (1, 1, 1))
    assert module.main([str(study), "dream"]) == 2
    assert "counts 5 seeds of dream and" in capsys.readouterr().err
    # An even count takes the lower middle run; a variant not in the study is refused.
    (runs / "dream" / "seed5.csv").unlink()
    (runs / "dream" / "seed4.csv").unlink()
    tables()
    assert report([str(study), "dream"])[0]["run"] == "seed0"
    assert module.main([str(study), "nothing"]) == 2
    assert "has no row of nothing" in capsys.readouterr().err
    # A table whose cells are not numbers, a metric compare does not know: named.
    summary = study / "summary.csv"
    with summary.open() as handle:
        rows = list(csv.DictReader(handle))
    for row in rows:
        row["seeds"] = "five" if row["variant"] == "dream" else row["seeds"]
    with summary.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    assert module.main([str(study), "dream"]) == 2
    assert "dream's seeds is missing or not a whole number" in capsys.readouterr().err
    (study / "sweep.yaml").write_text("metric: nosuch_metric\nbaseline: base\n")
    assert module.main([str(study), "dream"]) == 2
    assert "metric 'nosuch_metric' is none of" in capsys.readouterr().err


def test_verdict_table_quotes_the_rules_words_from_each_studys_tables(tmp_path, capsys):
    import json

    import yaml

    module = load_analysis_script("verdict_table")
    results = Path(__file__).resolve().parents[1] / "results"
    # The shaping study: its headline and its comparison against the dream as input, in
    # the sweep's layout; the figures README.md quotes.
    argv = [
        str(results / "shaping"),
        "--hypothesis", "H1", "ppo_dreamer_shaped", "ppo_state",
        "--hypothesis", "H2", "ppo_dreamer_shaped", "ppo_dreamer_input",
    ]  # fmt: skip
    assert module.main(argv) == 0
    rows = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["hypotheses"]
    assert [(r["P(AUC > baseline) [95 % CI]"], r["verdict"]) for r in rows] == [
        ("0.12 [0.00, 0.40]", "hurts"),
        ("0.36 [0.04, 0.80]", "no evidence either way"),
    ]
    assert [r["P, rollout_success_rate"] for r in rows] == ["0.12", "0.32"]
    # The four-task study: a borderline word, and a comparison compare wrote alone.
    argv = [
        str(results / "four_tasks"),
        "--hypothesis", "H1", "ppo_dreamer_shaped_four_tasks", "ppo_state_four_tasks",
        "--hypothesis", "H3", "ppo_dreamer_shaped_four_tasks", "ppo_dreamer_input_four_tasks",
    ]  # fmt: skip
    assert module.main(argv) == 0
    rows = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["hypotheses"]
    assert [(r["P(AUC > baseline) [95 % CI]"], r["verdict"]) for r in rows] == [
        ("0.18 [0.00, 0.50]", "no evidence either way (borderline)"),
        ("0.64 [0.20, 1.00]", "no evidence either way"),
    ]
    # A comparison the sweep does not write names the command that would; a name the
    # study does not run is refused as such.
    argv = [str(results / "shaping"), "--hypothesis", "H9", "ppo_dreamer_input", "ppo_state_shaped"]
    assert module.main(argv) == 2
    assert "--results_only" in capsys.readouterr().err
    argv = [str(results / "shaping"), "--hypothesis", "H9", "ppo_state_shaped", "ppo_image"]
    assert module.main(argv) == 2
    assert "ppo_image is not a variant of the study" in capsys.readouterr().err
    # A hypothesis whose planned seeds are not all in reads "not decided", with how many
    # have finished, whether its table is not written yet or holds part of the seeds.
    study = tmp_path / "partial"
    (study / "runs" / "sac").mkdir(parents=True)
    (study / "sweep.yaml").write_text(yaml.safe_dump({
        "baseline": "ppo", "total_timesteps": 32, "verdict": {"helps_above": 0.5},
        "variants": [{"config": "configs/rl/ppo.yaml", "seeds": [0, 1]},
                     {"config": "configs/rl/sac.yaml", "seeds": [0, 1]},
                     {"config": "configs/rl/her.yaml", "seeds": [0, 1]}],
        "comparisons": [{"baseline": "sac", "variants": ["her"]}],
    }))  # fmt: skip
    header = "step,success_rate\n"
    (study / "runs" / "sac" / "seed0.csv").write_text(header + "16,0.5\n32,0.5\n")
    (study / "runs" / "sac" / "seed1.csv").write_text(header + "16,0.5\n")  # cut at 16
    (study / "runs" / "ppo").mkdir()
    for seed in (0, 1):
        (study / "runs" / "ppo" / f"seed{seed}.csv").write_text(header + "16,0.5\n32,0.5\n")
    (study / "summary.csv").write_text(
        "variant,seeds,p_improvement_vs_ppo,p_improvement_vs_ppo_low,p_improvement_vs_ppo_high,"
        "verdict_vs_ppo\nppo,2,0.5,0.1,0.9,baseline\nsac,1,0.9,0.6,1.0,helps\n"
    )
    argv = [str(study), "--hypothesis", "H1", "sac", "ppo", "--hypothesis", "H4", "her", "sac"]
    assert module.main(argv) == 0
    rows = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["hypotheses"]
    assert [(r["seeds"], r["verdict"], r["P(AUC > baseline) [95 % CI]"]) for r in rows] == [
        ("1 of 2 against 2 of 2 finished", "not decided", "–"),  # not "helps" from 1 seed
        ("0 of 2 against 1 of 2 finished", "not decided", "–"),
    ]
    assert module.main([str(tmp_path), "--hypothesis", "H1", "a", "b"]) == 2
    assert "give a study's results folder" in capsys.readouterr().err
    (tmp_path / "sweep.yaml").write_text("- not a sweep config\n")
    assert module.main([str(tmp_path), "--hypothesis", "H1", "a", "b"]) == 2
    assert "sweep.yaml is not a sweep's config" in capsys.readouterr().err
    # A variant against itself, a verdict that is no rule, a table of another kind.
    argv = [str(results / "shaping"), "--hypothesis", "H1", "ppo_state", "ppo_state"]
    assert module.main(argv) == 2
    assert "ppo_state against itself" in capsys.readouterr().err
    (tmp_path / "sweep.yaml").write_text("baseline: b\nverdict: yes\n")
    assert module.main([str(tmp_path), "--hypothesis", "H1", "a", "b"]) == 2
    assert "its verdict is not a rule" in capsys.readouterr().err
    (tmp_path / "sweep.yaml").write_text("baseline: b\n")
    (tmp_path / "summary.csv").write_text("name,seeds\na,5\n")
    assert module.main([str(tmp_path), "--hypothesis", "H1", "a", "b"]) == 2
    assert "summary.csv has no variant column" in capsys.readouterr().err


def test_kernel_hashes_names_the_computations_another_kind_computes_otherwise(
    tmp_path, monkeypatch, capsys
):
    import json

    out = tmp_path / "kernel_hashes"
    argv = ["--steps", "2", "--out", str(out)]
    first = _run("kernel_hashes", argv, monkeypatch, capsys)
    (path,) = out.glob("*.json")
    record = json.loads(path.read_text())
    assert "no file of another kind yet" in first
    # The default variant renders, encodes and dreams: every computation is hashed.
    assert all(record["hashes"][name] for name in ("physics", "frames", "observation",
                                                   "encoder", "dream", "mlp"))  # fmt: skip
    # Another kind that dreamed otherwise, and this kind's file with other frames.
    other = {**record, "cpu_kind": "GenuineIntel avx2+avx512f+amx_tile"}
    other["hashes"] = {**record["hashes"], "dream": "0" * 16}
    (out / "GenuineIntel.json").write_text(json.dumps(other))
    mine = {**record, "hashes": {**record["hashes"], "frames": "1" * 16}}
    path.write_text(json.dumps(mine))
    second = _run("kernel_hashes", argv, monkeypatch, capsys)
    assert json.loads(path.read_text()) == mine  # kept, not overwritten
    rows = {line.split(" | ")[0].strip("| "): line.split(" | ")[1:] for line in
            second.splitlines() if line.startswith("| ") and "computation" not in line}  # fmt: skip
    # Columns: this kind's kept file, then the other kind. The rest came back alike.
    assert [cell.strip(" |") for cell in rows["frames"]] == ["differs", "same"]
    assert [cell.strip(" |") for cell in rows["dream"]] == ["same", "differs"]
    assert [cell.strip(" |") for cell in rows["physics"]] == ["same", "same"]
    assert "holds other hashes of this kind; kept as it was" in second
    (out / "notes.json").write_text("[1, 2]")
    with pytest.raises(ValueError, match="notes.json is not a file of kernel_hashes.py"):
        _run("kernel_hashes", argv, monkeypatch, capsys)
