"""Which commit a run records, and when it marks uncommitted changes."""

import subprocess

from src.rl.records.git import REPO, git_commit, uncommitted_files


def _git(repo, *args):
    subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True)


def test_only_changes_to_code_mark_the_commit(tmp_path):
    files = {
        "src/train.py": "x = 1\n",
        "configs/run.yaml": "a: 1\n",
        "results/study/summary.md": "| a |\n",
        "results/study/runs/v/seed0.csv": "step\n",
        "notebooks/n.ipynb": "{}\n",
        "README.md": "# r\n",
        "docs/guide.md": "# g\n",
    }
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    _git(tmp_path, "init", "-q")
    _git(tmp_path, "add", ".")
    _git(tmp_path, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "c")
    clean = git_commit(tmp_path)
    assert len(clean) == 40

    # What a sweep rewrites between trials, and prose: the code is still the commit's.
    for name in ("results/study/summary.md", "results/study/runs/v/seed0.csv",
                 "notebooks/n.ipynb", "README.md", "docs/guide.md"):  # fmt: skip
        (tmp_path / name).write_text("changed\n")
    (tmp_path / "untracked.py").write_text("y = 2\n")
    assert git_commit(tmp_path) == clean

    for name in ("src/train.py", "configs/run.yaml"):
        (tmp_path / name).write_text("changed\n")
        assert git_commit(tmp_path) == f"{clean} (with uncommitted changes)", name
        _git(tmp_path, "checkout", "-q", "--", name)


def test_the_default_checkout_is_the_repository_root():
    # What a run's commits.txt judges (git_commit with no argument): the whole checkout,
    # configs included, with NOT_CODE's paths taken from its root.
    assert (REPO / "pyproject.toml").is_file() and (REPO / "configs").is_dir()


def test_outside_a_checkout_the_commit_is_unknown(tmp_path):
    assert git_commit(tmp_path).startswith("unknown")


def test_uncommitted_files_names_the_read_files_git_does_not_hold(tmp_path):
    for name in ("src/a.py", "src/b.py", "src/c.py"):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text("x = 1\n")
    _git(tmp_path, "init", "-q")
    _git(tmp_path, "add", ".")
    _git(tmp_path, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "c")
    read = [tmp_path / "src" / name for name in ("a.py", "b.py", "new.py")]
    (tmp_path / "src" / "new.py").write_text("y = 1\n")  # untracked
    (tmp_path / "src" / "c.py").write_text("changed\n")  # changed, but not read
    assert uncommitted_files(read, tmp_path) == ["src/new.py"]
    (tmp_path / "src" / "a.py").write_text("changed\n")
    _git(tmp_path, "mv", "src/b.py", "src/b2.py")  # a staged rename: b.py is gone
    assert uncommitted_files(read, tmp_path) == ["src/a.py", "src/b.py", "src/new.py"]
    # Files outside the checkout are not git's to judge.
    assert uncommitted_files([tmp_path.parent / "elsewhere.py"], tmp_path) == []
    assert uncommitted_files(read[:1], tmp_path / "src" / "..") == ["src/a.py"]


def test_outside_a_checkout_uncommitted_files_is_unknown(tmp_path):
    (tmp_path / "a.py").write_text("x = 1\n")
    assert uncommitted_files([tmp_path / "a.py"], tmp_path) is None
