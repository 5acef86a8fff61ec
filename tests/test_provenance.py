"""Which commit a run records, and when it marks uncommitted changes."""

import subprocess

from src.utils.provenance import git_commit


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


def test_outside_a_checkout_the_commit_is_unknown(tmp_path):
    assert git_commit(tmp_path).startswith("unknown")
