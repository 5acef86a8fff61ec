import os

import pytest

from src.utils.io import atomic_path


def test_atomic_path_replaces_only_on_success(tmp_path):
    target = tmp_path / "file.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half-written")
            raise RuntimeError("interrupted")
    assert target.read_text() == "old"
    with atomic_path(target) as tmp:
        tmp.write_text("new")
    assert target.read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt"]
    assert os.stat(target).st_mode & 0o777 == 0o666 & ~_current_umask()


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_check_output_file_names_what_stands_in_the_way(tmp_path, monkeypatch):
    from src.utils.io import check_output_file

    (tmp_path / "folder.zip").mkdir()
    with pytest.raises(ValueError, match=r"--out .*folder.zip: that is a directory"):
        check_output_file(tmp_path / "folder.zip", "--out")
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match=r"file is a file, not a folder"):
        check_output_file(tmp_path / "file" / "deeper" / "x.zip", "--out")
    with pytest.raises(ValueError, match="exists; pass --overwrite"):
        check_output_file(tmp_path / "file", "--out", overwrite=False)
    assert (
        check_output_file(tmp_path / "new" / "x.zip", overwrite=False) == tmp_path / "new" / "x.zip"
    )
    # A folder this process may not write in (a read-only mount: root writes through a
    # chmod, so the refusal is simulated) is named before anything is written.
    monkeypatch.setattr("src.utils.io.os.access", lambda path, mode: False)
    with pytest.raises(ValueError, match=r"--out .*x.zip: the folder .* is not writable"):
        check_output_file(tmp_path / "new" / "x.zip", "--out")
    monkeypatch.undo()
    # atomic_path says the same, as the project's error, where no command checked first.
    with pytest.raises(ValueError, match="cannot write .*folder.zip: that is a directory"):
        with atomic_path(tmp_path / "folder.zip"):
            pass


def test_atomic_paths_replace_files_together_or_not_at_all(tmp_path):
    from src.utils.io import atomic_paths

    weights, config = tmp_path / "m.safetensors", tmp_path / "m.json"
    weights.write_text("old weights")
    config.write_text("old config")
    with pytest.raises(RuntimeError):
        with atomic_paths([weights, config]) as (new_weights, new_config):
            new_weights.write_text("new weights")
            raise RuntimeError("the config could not be written")
    # Not new weights beside the old config: both as they were, no temporary left.
    assert (weights.read_text(), config.read_text()) == ("old weights", "old config")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.json", "m.safetensors"]
    with atomic_paths([weights, config]) as (new_weights, new_config):
        assert new_weights.suffix == ".safetensors" and new_config.suffix == ".json"
        new_weights.write_text("new weights")
        new_config.write_text("new config")
    assert (weights.read_text(), config.read_text()) == ("new weights", "new config")
    # A target that cannot be written is refused before anything is.
    config.unlink()
    config.mkdir()
    with pytest.raises(ValueError, match="m.json: that is a directory"):
        with atomic_paths([weights, config]):
            raise AssertionError("nothing is written")
    assert weights.read_text() == "new weights"
