"""A run's fingerprint (src/rl/records/fingerprint.py), and which runs of a study shared their
learning code from git alone (scripts/analysis/learning_code_versions.py)."""

from __future__ import annotations

import csv
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import load_analysis_script

from src.rl.config import parse_config
from src.rl.records import fingerprint, run_fingerprints

REPO = Path(__file__).resolve().parents[1]
STATE = str(REPO / "configs" / "rl" / "ppo_state.yaml")


def _git(repo: Path, *args: str) -> str:
    return subprocess.run(
        ["git", "-C", str(repo), *args], check=True, capture_output=True, text=True
    ).stdout


def _commit(repo: Path, message: str = "c") -> str:
    if not (repo / ".git").exists():
        _git(repo, "init", "-q")
    _git(repo, "add", "-A")
    _git(repo, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", message)
    return _git(repo, "rev-parse", "HEAD").strip()


def _write(root: Path, files: dict[str, str]) -> None:
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)


def _config(*extra: str):
    return parse_config(["--config", STATE, *extra])[0]


def _model(tmp_path: Path, weights: bytes) -> Path:
    path = tmp_path / "model.safetensors"
    path.write_bytes(weights)
    path.with_suffix(".json").write_text("{}")
    return path


def test_the_fingerprint_is_stable_and_changes_with_config_model_and_source(tmp_path, monkeypatch):
    monkeypatch.setattr(fingerprint, "SOURCE_ROOT", tmp_path / "src")
    _write(tmp_path, {"src/learn.py": "x = 1\n"})
    sources = ["src/learn.py"]

    def hashed(config, dtype="float32"):
        return run_fingerprints.digest(fingerprint.fingerprint_parts(config, dtype, sources))

    base = fingerprint.fingerprint_parts(_config(), "float32", sources)
    assert base["model"] is None and base["precision"]["imagination"] is None
    assert hashed(_config()) == run_fingerprints.digest(base)
    # The seed, the budget, checkpointing and where the run goes decide no learning.
    same = _config("--seed", "7", "--total_timesteps", "5", "--checkpoint_freq", "3",
                   "--output_dir", str(tmp_path / "elsewhere"))  # fmt: skip
    assert hashed(same) == run_fingerprints.digest(base)
    # A default spelt out is the same config.
    assert hashed(_config("--env.kwargs.object_noise_ratio", "0.0005")) == hashed(_config())

    changed = fingerprint.fingerprint_parts(_config("--ppo.gamma", "0.98"), "float32", sources)
    assert run_fingerprints.digest(changed) != run_fingerprints.digest(base)
    assert run_fingerprints.differing_parts(base, changed) == ["config (ppo.gamma 0.99 → 0.98)"]
    assert hashed(_config(), "bfloat16") != hashed(_config())

    (tmp_path / "src" / "learn.py").write_text("x = 2\n")
    edited = fingerprint.fingerprint_parts(_config(), "float32", sources)
    assert run_fingerprints.differing_parts(base, edited) == ["source (src/learn.py changed)"]

    dreamer = [
        "--config", str(REPO / "configs" / "rl" / "ppo_dreamer.yaml"),
        "--env.kwargs.checkpoint", str(_model(tmp_path, b"weights one")),
    ]  # fmt: skip
    first = fingerprint.fingerprint_parts(parse_config(dreamer)[0], "float32", sources)
    assert set(first["model"]) == {"safetensors", "json"}
    assert first["precision"]["imagination"] in ("32", "bf16")
    _model(tmp_path, b"weights two")
    second = fingerprint.fingerprint_parts(parse_config(dreamer)[0], "float32", sources)
    (difference,) = run_fingerprints.differing_parts(first, second)
    assert difference.startswith("model (safetensors ")
    # The path is not the model: the same bytes elsewhere are the same fingerprint.
    moved = tmp_path / "moved"
    moved.mkdir()
    for name in ("model.safetensors", "model.json"):
        (moved / name).write_bytes((tmp_path / name).read_bytes())
    dreamer[-1] = str(moved / "model.safetensors")
    third = fingerprint.fingerprint_parts(parse_config(dreamer)[0], "float32", sources)
    assert run_fingerprints.digest(third) == run_fingerprints.digest(second)


def test_a_run_records_its_fingerprint_dirty_and_a_resume_with_another(
    tmp_path, monkeypatch, capsys
):
    checkout = tmp_path / "checkout"
    _write(checkout, {"src/learn.py": "x = 1\n", "src/cli.py": "y = 1\n"})
    commit = _commit(checkout)
    monkeypatch.setattr(fingerprint, "SOURCE_ROOT", checkout / "src")
    for name in ("learn", "cli"):  # as if the run had imported both
        spec = importlib.util.spec_from_file_location(f"_fp_{name}", checkout / f"src/{name}.py")
        monkeypatch.setitem(sys.modules, f"_fp_{name}", importlib.util.module_from_spec(spec))
    assert fingerprint.loaded_learning_sources() == ["src/learn.py"]  # cli.py only launches

    run_dir = tmp_path / "run"
    first = fingerprint.record_run_fingerprint(run_dir, _config(), "float32", 0)
    assert (first["dirty"], first["uncommitted"], first["commit"]) == (False, [], commit)
    # A change to a file the run does not train with leaves it clean.
    (checkout / "src" / "cli.py").write_text("y = 2\n")
    assert not fingerprint.record_run_fingerprint(run_dir, _config(), "float32", 0)["dirty"]
    # A resume on an uncommitted edit of its code: dirty, and a second fingerprint.
    (checkout / "src" / "learn.py").write_text("x = 2\n")
    second = fingerprint.record_run_fingerprint(run_dir, _config(), "float32", 64)
    assert (second["dirty"], second["uncommitted"]) == (True, ["src/learn.py"])
    assert "source (src/learn.py changed)" in capsys.readouterr().out

    recorded = run_fingerprints.read_fingerprints(run_dir / run_fingerprints.FINGERPRINT_FILE)
    assert recorded.hashes == [first["fingerprint"], second["fingerprint"]]
    assert recorded.dirty
    assert recorded.describe() == (
        f"{first['fingerprint']} then {second['fingerprint']} (dirty) from step 64"
    )
    # Started over from step 0 (killed before its first checkpoint): one fingerprint again.
    (checkout / "src" / "learn.py").write_text("x = 1\n")
    fingerprint.record_run_fingerprint(run_dir, _config(), "float32", 0)
    again = run_fingerprints.read_fingerprints(run_dir / run_fingerprints.FINGERPRINT_FILE)
    assert again.hashes == [first["fingerprint"]] and not again.dirty
    assert len(json.loads((run_dir / run_fingerprints.FINGERPRINT_FILE).read_text())["starts"]) == 4


def test_what_a_start_does_before_its_fingerprint_is_written_waits_for_a_readable_file(
    tmp_path,
):
    run_dir = tmp_path / "run"
    seen = []

    def before_write(start):  # what the file holds when the start is about to be added
        path = run_dir / run_fingerprints.FINGERPRINT_FILE
        seen.append((start["step"], len(json.loads(path.read_text())["starts"])))

    fingerprint.record_run_fingerprint(run_dir, _config(), "float32", 0)
    fingerprint.record_run_fingerprint(run_dir, _config(), "float32", 0, before_write)
    assert seen == [(0, 1)]  # read, and not yet holding this start
    (run_dir / run_fingerprints.FINGERPRINT_FILE).write_text("{not json")
    with pytest.raises(ValueError, match="not a readable run fingerprint"):
        fingerprint.record_run_fingerprint(run_dir, _config(), "float32", 0, before_write)
    assert seen == [(0, 1)]  # a refused start did nothing to the run directory


def test_a_damaged_fingerprint_file_is_an_error_naming_it(tmp_path):
    path = tmp_path / run_fingerprints.FINGERPRINT_FILE
    assert run_fingerprints.read_fingerprints(path) is None
    damaged = {
        '{"starts": [{"step": 0, "fingerprint": "ab"}], "fingerprints": {}}': "no parts of ab",
        '{"fingerprints": {}}': "no 'starts'",
        "[]": "a JSON list, not a mapping",
        '{"starts": [], "fingerprints": {}}': "no starts",
        "{not json": "Expecting property name",
    }
    for text, reason in damaged.items():
        path.write_text(text)
        with pytest.raises(ValueError, match="not a readable run fingerprint") as error:
            run_fingerprints.read_fingerprints(path)
        message = str(error.value)
        assert message.startswith(str(path)) and reason in message, message
        assert "put the run's own back, or move it aside" in message


def test_code_versions_of_a_study_from_git(tmp_path):
    repo = tmp_path / "repo"
    config = "# the variant\nvariant: v\nppo:\n  gamma: 0.99\n"
    _write(repo, {
        "src/__init__.py": "",
        "src/rl/__init__.py": "",
        # Imported at the top, and inside a function, relatively.
        "src/rl/train.py": "from src.utils import helper\ndef main():\n    from .config import x\n",
        "src/rl/config.py": "x = 1\n",
        "src/study/compare.py": "from src.rl import train\n",
        "src/utils/__init__.py": "",
        "src/utils/helper.py": "def f():\n    return 1\n",
        "src/utils/unused.py": "z = 1\n",
        "configs/rl/v.yaml": config,
    })  # fmt: skip
    first = _commit(repo)
    _write(repo, {"src/utils/unused.py": "z = 2\n", "src/study/compare.py": "w = 1\n"})
    not_imported = _commit(repo)
    _write(repo, {"src/utils/helper.py": 'def f():\n    """Say why."""\n    return 1  # one\n',
                  "configs/rl/v.yaml": config.replace("# the variant", "# a comment")})  # fmt: skip
    prose_only = _commit(repo)
    _write(repo, {"src/utils/helper.py": "def f():\n    return 2\n"})
    helper_changed = _commit(repo)
    _write(repo, {"configs/rl/v.yaml": config.replace("0.99", "0.98")})
    config_changed = _commit(repo)
    assert len({first, not_imported, prose_only, helper_changed, config_changed}) == 5

    results = tmp_path / "results" / "study"
    _write(results, {
        "sweep.yaml": "variants:\n- config: configs/rl/v.yaml\n  seeds: [0]\noverrides: {}\n",
        "commit.txt": "".join(f"v/seed{seed} {text}\n" for seed, text in enumerate([
            first,
            not_imported,
            prose_only,
            helper_changed,
            f"{first} then {helper_changed} from step 64",
            f"{first} (with uncommitted changes)",
            config_changed,
            "unknown (the run did not record it)",
        ])),
    })  # fmt: skip
    script = load_analysis_script("learning_code_versions")
    analysis = script.analyse(results, repo)
    files = analysis["sources"][first]
    assert sorted(files) == [
        "src/__init__.py", "src/rl/__init__.py", "src/rl/config.py", "src/rl/train.py",
        "src/utils/__init__.py", "src/utils/helper.py",
    ]  # fmt: skip
    codes = {row["run"]: row["code"] for row in analysis["runs"]}
    assert codes["v/seed0"] == codes["v/seed1"] == codes["v/seed2"] == "V1"
    assert codes["v/seed3"] == "V2"
    assert codes["v/seed4"] == "mixed: V1 then V2 from step 64"
    assert codes["v/seed5"].startswith("unknown") and "uncommitted" in codes["v/seed5"]
    assert codes["v/seed6"] == "V3"
    assert codes["v/seed7"].startswith("unknown")
    assert {label: (v["source"], v["config"]) for label, v in analysis["versions"].items()} == {
        "V1": ("S1", "C1"),
        "V2": ("S2", "C1"),
        "V3": ("S2", "C2"),
    }

    out = tmp_path / "code_versions.md"
    assert script.main(["--results", str(results), "--repo", str(repo), "--out", str(out)]) == 0
    text = out.read_text()
    assert "seed0, seed1 and seed2 share V1" in text
    assert "src/utils/helper.py: f" in text  # what changed between S1 and S2
    assert "`ppo.gamma` 0.99 → 0.98" in text
    # Not a study's folder, or a bad --out: named before git is read (an error line
    # where the script runs as one, through src.utils.errors.exit_status).
    with pytest.raises(ValueError, match="commit.txt does not exist"):
        script.analyse(tmp_path / "nothing", repo)
    with pytest.raises(ValueError, match="that is a directory"):
        script.main(["--results", str(results), "--repo", str(repo), "--out", str(tmp_path)])


def _committed_run(results: Path, variant: str, seed: int, parts: dict | None, dirty=False):
    """A per-run CSV as compare commits it, its fingerprint beside it unless ``parts`` is
    None."""
    from src.study.compare import RUN_CSV_COLUMNS

    path = results / "runs" / variant / f"seed{seed}.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = [",".join(RUN_CSV_COLUMNS)]
    rows += [f"{16 * k},{(k + seed) % 2},0.0,8.0,{k}.0,0.5" for k in range(1, 4)]
    path.write_text("\n".join(rows) + "\n")
    if parts is not None:
        start = {"step": 0, "fingerprint": run_fingerprints.digest(parts), "dirty": dirty,
                 "uncommitted": ["src/x.py"] * dirty, "commit": "c"}  # fmt: skip
        recorded = run_fingerprints.RunFingerprints([start], {start["fingerprint"]: parts})
        run_fingerprints.write_fingerprints(recorded, run_fingerprints.fingerprint_path(path))


def test_compare_marks_mixed_and_unknown_variants_and_strict_refuses_them(tmp_path, capsys):
    from src.cli import main as cli_main
    from src.study.compare import compare

    same = fingerprint.fingerprint_parts(_config(), "float32", [])
    other = fingerprint.fingerprint_parts(_config("--ppo.gamma", "0.98"), "float32", [])
    results = tmp_path / "committed"
    for seed in (0, 1):
        _committed_run(results, "one", seed, same, dirty=seed == 1)
        _committed_run(results, "unknown", seed, None)
    _committed_run(results, "mixed", 0, same)
    _committed_run(results, "mixed", 1, other)

    out = tmp_path / "out"
    assert cli_main(["compare", str(results), "--out", str(out), "--reps", "20", "--strict"]) == 2
    error = capsys.readouterr().err
    assert "--strict" in error and "mixed (MIXED: " in error
    assert "unknown (unknown: 2 of 2 runs record none)" in error and "one (" not in error
    assert not out.exists()

    compare([results], out, reps=20)
    printed = capsys.readouterr().out
    with (out / "summary.csv").open() as handle:
        marks = {row["variant"]: row["fingerprint"] for row in csv.DictReader(handle)}
    hashes = run_fingerprints.digest(same), run_fingerprints.digest(other)
    assert marks == {
        "one": f"{hashes[0]} (dirty)",
        "mixed": f"MIXED: {hashes[0]}, {hashes[1]}",
        "unknown": "unknown: 2 of 2 runs record none",
    }
    for table in ((out / "summary.md").read_text(), printed):
        assert f"MIXED: {hashes[0]}, {hashes[1]}" in table and "unknown: 2 of 2" in table
    assert f"| {hashes[0]} (dirty) " in (out / "per_run.md").read_text()
    assert f"MIXED mixed: {hashes[1]} differs from {hashes[0]} in config (ppo.gamma" in printed
    # The committed copies keep each run's fingerprint, and none for a run without.
    copied = run_fingerprints.read_fingerprints(out / "runs" / "mixed" / "seed1.fingerprint.json")
    assert copied.hashes == [hashes[1]]
    assert not (out / "runs" / "unknown" / "seed0.fingerprint.json").exists()


X86 = """processor\t: 0
vendor_id\t: AuthenticAMD
model name\t: AMD EPYC 9B14
flags\t\t: fpu sse2 avx fma avx2 avx512f avx512bw avx512_bf16

processor\t: 1
vendor_id\t: AuthenticAMD
model name\t: AMD EPYC 9B14
flags\t\t: fpu sse2 avx fma avx2 avx512f avx512bw avx512_bf16
"""
ARM = "processor\t: 0\nFeatures\t: fp asimd bf16\nCPU implementer\t: 0x41\n"


def test_the_cpu_kind_is_read_from_cpuinfo(tmp_path):
    from src.utils.cpu import CpuKind, describe_kind, read_cpu_kind

    (tmp_path / "x86").write_text(X86)
    (tmp_path / "arm").write_text(ARM)
    x86 = read_cpu_kind(tmp_path / "x86")
    assert x86 == CpuKind("AuthenticAMD", "AMD EPYC 9B14", ("avx2", "avx512f", "avx512_bf16"))
    assert describe_kind(x86.vendor, x86.features) == "AuthenticAMD avx2+avx512f+avx512_bf16"
    # ARM has none of the x86 features; a machine without cpuinfo has unknown ones.
    assert read_cpu_kind(tmp_path / "arm").features == ()
    assert describe_kind("0x41", ()) == "0x41 no avx2/avx512f"
    assert read_cpu_kind(tmp_path / "missing").features is None
    assert describe_kind("arm64", None) == "arm64 (features unknown)"


def test_the_fingerprint_records_the_cpu_kind_and_each_start_its_model_and_time(
    tmp_path, monkeypatch
):
    from src.utils.cpu import CpuKind

    monkeypatch.setattr(fingerprint, "SOURCE_ROOT", tmp_path / "src")
    _write(tmp_path, {"src/learn.py": "x = 1\n"})

    def parts(*features):
        kind = CpuKind("AuthenticAMD", "AMD EPYC", features)
        monkeypatch.setattr(fingerprint, "read_cpu_kind", lambda: kind)
        return fingerprint.fingerprint_parts(_config(), "float32", ["src/learn.py"])

    avx2, avx512 = parts("avx2"), parts("avx2", "avx512f")
    assert avx2["precision"]["cpu_features"] == ["avx2"]
    assert run_fingerprints.cpu_kind_of(avx2) == "AuthenticAMD avx2"
    assert run_fingerprints.digest(avx2) != run_fingerprints.digest(avx512)
    assert run_fingerprints.differing_parts(avx2, avx512) == [
        "precision (cpu_features ['avx2'] → ['avx2', 'avx512f'])"
    ]
    # A fingerprint from before kinds were recorded: unknown, not an error.
    old = json.loads(json.dumps(avx2))
    del old["precision"]["cpu_vendor"], old["precision"]["cpu_features"]
    assert run_fingerprints.cpu_kind_of(old) is None

    start = fingerprint.record_run_fingerprint(tmp_path / "run", _config(), "float32", 0)
    assert start["cpu_model"] == "AMD EPYC"
    assert start["started_at"].endswith("+00:00")  # UTC, microseconds: each attempt its own
    again = fingerprint.record_run_fingerprint(tmp_path / "other", _config(), "float32", 0)
    assert again["started_at"] != start["started_at"]


def test_a_variable_that_picks_other_kernels_is_in_the_fingerprint_and_none_set_adds_nothing(
    tmp_path, monkeypatch
):
    from src.utils.cpu import KERNEL_ENVIRONMENT, CpuKind

    monkeypatch.setattr(fingerprint, "SOURCE_ROOT", tmp_path / "src")
    _write(tmp_path, {"src/learn.py": "x = 1\n"})
    kind = CpuKind("AuthenticAMD", "AMD EPYC", ("avx2", "avx512f"))
    monkeypatch.setattr(fingerprint, "read_cpu_kind", lambda: kind)
    for name in KERNEL_ENVIRONMENT:
        monkeypatch.delenv(name, raising=False)

    def parts():
        return fingerprint.fingerprint_parts(_config(), "float32", ["src/learn.py"])

    plain = parts()
    # None set: the part a run recorded before these variables were, the same hash.
    assert set(plain["precision"]) == {
        "imagination", "first_layer_dtype", "cpu_bfloat16_native", "cpu_vendor",
        "cpu_features",
    }  # fmt: skip
    monkeypatch.setenv("MKL_CBWR", "AVX2")
    monkeypatch.setenv("ATEN_CPU_CAPABILITY", "avx2")
    capped = parts()
    assert capped["precision"]["kernel_environment"] == {
        "ATEN_CPU_CAPABILITY": "avx2", "MKL_CBWR": "AVX2",
    }  # fmt: skip
    # Another fingerprint, though the kind is the same: the sweep refuses to mix them.
    assert run_fingerprints.cpu_kind_of(capped) == run_fingerprints.cpu_kind_of(plain)
    assert run_fingerprints.digest(capped) != run_fingerprints.digest(plain)
    (difference,) = run_fingerprints.differing_parts(plain, capped)
    assert difference.startswith("precision (") and "MKL_CBWR" in difference
    assert "ATEN_CPU_CAPABILITY" in difference


def test_runs_that_differ_only_in_cpu_features_are_marked_mixed_and_old_ones_unknown(
    tmp_path, capsys
):
    from src.study.compare import compare
    from src.utils.cpu import describe_kind

    base = fingerprint.fingerprint_parts(_config(), "float32", [])

    def on(features):
        parts = json.loads(json.dumps(base))
        parts["precision"].update({"cpu_vendor": "AuthenticAMD", "cpu_features": features})
        return parts

    old = json.loads(json.dumps(base))
    del old["precision"]["cpu_vendor"], old["precision"]["cpu_features"]
    results = tmp_path / "committed"
    _committed_run(results, "kinds", 0, on(["avx2"]))
    _committed_run(results, "kinds", 1, on(["avx2", "avx512f", "avx512_bf16"]))
    _committed_run(results, "one", 0, on(["avx2"]))
    _committed_run(results, "one", 1, on(["avx2"]))
    _committed_run(results, "old", 0, old)
    _committed_run(results, "old", 1, old)
    # From before kinds were kept, one run with bfloat16 units and one without: two kinds.
    other = json.loads(json.dumps(old))
    other["precision"]["cpu_bfloat16_native"] = not old["precision"]["cpu_bfloat16_native"]
    _committed_run(results, "old_units", 0, old)
    _committed_run(results, "old_units", 1, other)

    compare([results], tmp_path / "out", reps=20)
    printed = capsys.readouterr().out
    with (tmp_path / "out" / "summary.csv").open() as handle:
        rows = {row["variant"]: row for row in csv.DictReader(handle)}
    avx2, avx512 = describe_kind("AuthenticAMD", ["avx2"]), "AuthenticAMD avx2+avx512f+avx512_bf16"
    assert rows["kinds"]["fingerprint"].startswith("MIXED: ")
    assert rows["kinds"]["cpu_kind"] == f"MIXED: {avx2} (1 runs), {avx512} (1 runs)"
    assert rows["one"]["cpu_kind"] == avx2 and not rows["one"]["fingerprint"].startswith("MIXED")
    assert rows["old"]["cpu_kind"] == "unknown: 2 of 2 runs record none"
    assert rows["old_units"]["cpu_kind"].startswith("MIXED: ")
    assert "bfloat16 units (1 runs)" in rows["old_units"]["cpu_kind"]
    assert "no bfloat16 units (1 runs)" in rows["old_units"]["cpu_kind"]
    assert f"MIXED CPU kinds: {avx2} (1 runs), {avx512} (1 runs)" in printed
    assert "differs from" in printed and "in precision (cpu_features ['avx2'] → " in printed
    summary = (tmp_path / "out" / "summary.md").read_text()
    assert f"The runs trained on 2 CPU kinds ({avx2}, {avx512}; the CPU kind column)" in summary


def test_code_versions_follow_a_list_of_bases_as_parse_config_does(tmp_path):
    """A variant over two bases at a commit reads as ``rl --config`` reads it today: each
    base over the ones before it, the variant over all; a missing base is no config."""
    from src.study.code_versions import Git, variant_config

    repo = tmp_path / "repo"
    _write(repo, {
        "configs/rl/base.yaml": "algo: ppo\nppo:\n  gamma: 0.99\n  n_steps: 1024\nseed: 1\n",
        "configs/rl/overlays/long.yaml": "ppo:\n  n_steps: 4096\nenv:\n  max_episode_steps: 600\n",
        "configs/rl/v.yaml":
            "base: [base.yaml, overlays/long.yaml]\nvariant: v\nppo:\n  gamma: 0.9\n",
        "configs/rl/broken.yaml": "base: [base.yaml, missing.yaml]\nvariant: b\n",
    })  # fmt: skip
    commit = _commit(repo)
    git = Git(repo)
    config = variant_config(git, commit, "configs/rl/v.yaml", {"env.n_envs": 2})
    assert config == {
        "algo": "ppo",
        "ppo": {"gamma": 0.9, "n_steps": 4096},
        "env": {"max_episode_steps": 600, "n_envs": 2},
    }
    assert variant_config(git, commit, "configs/rl/broken.yaml", {}) is None


def test_code_versions_reads_the_default_subgoal_model_of_each_commit(tmp_path):
    """A config that names no model loaded the default of its own commit: the file that
    commit's predictor.py names, subgoal_cpu before that name existed."""
    import subprocess

    from src.study.code_versions import SHIPPED_MODEL, Git, default_model_at, model_blobs

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", "-C", str(tmp_path), *args], capture_output=True, text=True, check=True
        ).stdout.strip()

    git("init", "-q")
    git("config", "user.email", "t@example.com")
    git("config", "user.name", "t")
    predictor = tmp_path / "src" / "diffusion" / "predictor.py"
    predictor.parent.mkdir(parents=True)
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "other.safetensors").write_bytes(b"weights")
    predictor.write_text("# before the name\n")
    git("add", "-A")
    git("commit", "-q", "-m", "old")
    old = git("rev-parse", "HEAD")
    predictor.write_text('SHIPPED_MODEL_NAME = "other.safetensors"\n')
    git("commit", "-q", "-am", "new")
    new = git("rev-parse", "HEAD")
    repo = Git(tmp_path)
    assert default_model_at(repo, old) == SHIPPED_MODEL
    assert default_model_at(repo, new) == "checkpoints/other.safetensors"
    blobs = model_blobs(repo, new, {"env": {"id": "DreamerKitchen-v0", "kwargs": {}}})
    assert blobs["checkpoints/other.safetensors"] == repo.blob_id(
        new, "checkpoints/other.safetensors"
    )
    named = {"env": {"kwargs": {"checkpoint": "other.safetensors"}}}  # a bare shipped name
    assert model_blobs(repo, new, named)["checkpoints/other.safetensors"] is not None
