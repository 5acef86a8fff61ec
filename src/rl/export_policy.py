"""``python -m src.cli export_policy --policy RUN_OR_ZIP --out checkpoints/<name>.zip``:
a trained agent as a small file to ship, the way ``evaluate`` and ``quickstart`` read it.

Writes three files side by side:

- ``<name>.zip``: the policy's weights and step counters alone (SB3's zip layout,
  :func:`save_policy`): no optimizer state, which makes a PPO checkpoint three times as
  big, and nothing pickled;
- ``<name>.npz``: the VecNormalize statistics it acts with (when its config normalises);
- ``<name>.yaml``: its rl config, headed by where the weights come from (run, step, the
  commits that trained it). The three are written together: none replaces an earlier
  export's until all are written, and an existing ``--out`` is replaced only with
  ``--overwrite``. ``output_dir`` is dropped: it names a directory of the
  machine that trained it. ``--deterministic`` sets how the policy acts when
  ``evaluate`` and ``quickstart`` run it (its ``eval.deterministic``; default: the run's).

The policy is loaded into the model its config builds before anything is written, so a
checkpoint that does not fit its config is refused. A subgoal model named in the config
(``env.kwargs.checkpoint``) must travel with the policy; a shipped one does.

The YAML names the subgoal model the policy dreams with and records its hash, so that a
later change of the env's default never changes what an exported policy dreams:
``env.kwargs.checkpoint`` is set to the default's bare shipped name where the config
named none, and the header records the SHA-256 of the model's file and of the ``.json``
beside it (``evaluate``, ``quickstart`` and everything that loads the policy through
:func:`src.rl.evaluate.load_policy` refuse it when the file they find has another). A run
that recorded the model it trained with (its ``fingerprint.json``) is refused when its
config now resolves to another file: a run trained before a change of the default,
whose config names none, gets the fix in the error
(:func:`src.rl.evaluate.check_trained_model`, which ``evaluate`` applies alike).
"""

from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path

import yaml
from jsonargparse import ActionYesNo, ArgumentParser

from src.rl.evaluate import (
    load_policy,
    model_record_lines,
    policy_files,
    run_of,
)
from src.rl.records.commits import read_run_commits
from src.rl.records.fingerprint import encoder_files, model_files
from src.rl.runs.checkpoints import save_policy
from src.utils.errors import exit_status
from src.utils.io import atomic_paths, check_output_file, file_sha256


def exported_source(policy_zip: Path) -> dict | None:
    """Where an exported policy's weights came from (the run's checkpoint, its step and
    commits), as :func:`save_policy` keeps it in the zip's ``data``; None for a zip
    without it (a run's own checkpoint)."""
    try:
        with zipfile.ZipFile(policy_zip) as archive:
            source = json.loads(archive.read("data")).get("source")
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None
    return source if isinstance(source, dict) and "model" in source else None


def export_policy(
    policy: Path,
    out: Path,
    config: Path | None = None,
    deterministic: bool | None = None,
    overwrite: bool = True,
) -> dict:
    """Write ``out`` (.zip) and its .npz and .yaml from the saved ``policy``, together
    (all three are written before any replaces an earlier export); returns what was
    written. ``ValueError`` names what is missing or wrong; with ``overwrite`` False, an
    existing ``out`` is refused (the command line's default)."""
    out = Path(out)
    if out.suffix != ".zip":
        raise ValueError(f"--out {out}: expected a path ending in .zip (the policy's file)")
    model_path, config_path, normalization = policy_files(Path(policy), config)
    targets = [out, out.with_suffix(".npz"), out.with_suffix(".yaml")]
    sources = {Path(path).resolve() for path in (model_path, config_path, normalization) if path}
    if any(path.resolve() in sources for path in targets):
        raise ValueError(
            f"--out {out} is the policy being exported: its header (the run and commits it "
            "came from) would be replaced by this file's name; export to another name"
        )
    for path in targets:
        check_output_file(path, "--out", overwrite=overwrite)
    model, env, experiment, _ = load_policy(policy, seed=0, config=config)
    env.close()
    run_dir = run_of(model_path)
    subgoal_files = model_files(experiment)  # [] for a policy that imagines nothing
    encoder = encoder_files(experiment)  # [] for a policy that reads no latent
    commits = read_run_commits(run_dir) if run_dir is not None else []
    source = {"model": str(model_path), "step": int(model.num_timesteps), "commits": commits}
    # An exported policy exported again keeps where its weights first came from.
    earlier = exported_source(model_path) if run_dir is None else None
    if earlier is not None and earlier.get("step") == source["step"]:
        source = {**earlier, "exported_from": str(model_path)}
        commits = list(source.get("commits") or [])

    written = {"policy": str(out), "step": source["step"], "variant": experiment.variant}
    written["deterministic"] = (
        experiment.eval.deterministic if deterministic is None else deterministic
    )
    if normalization is not None:
        written["normalization"] = str(out.with_suffix(".npz"))
    values = yaml.safe_load(config_path.read_text())
    values.pop("output_dir", None)
    values["resume"] = False
    if deterministic is not None:
        values.setdefault("eval", {})["deterministic"] = deterministic
    header = (
        f"# {experiment.variant} policy exported by `python -m src.cli export_policy`\n"
        f"# from {source['model']} (step {source['step']}),\n"
        f"# trained from commit(s) {', '.join(commits) or 'unknown'}.\n"
    )
    if "exported_from" in source:
        header += f"# (exported again, from {source['exported_from']}.)\n"
    if subgoal_files:
        # Named, so that a later default does not change it: the default's bare shipped
        # name where the config named none (it resolves wherever the project is installed).
        kwargs = values.setdefault("env", {}).setdefault("kwargs", {})
        named = experiment.env.kwargs.get("checkpoint")  # the config's, its bases' included
        kwargs["checkpoint"] = named or subgoal_files[0].name
        if not named:
            header += (
                f"# env.kwargs.checkpoint {subgoal_files[0].name}: the env's default when "
                "exported (the config named none).\n"
            )
    if encoder:
        # The frame encoder likewise, by name and hash.
        kwargs = values.setdefault("env", {}).setdefault("kwargs", {})
        kwargs["encoder"] = experiment.env.kwargs.get("encoder") or encoder[0].name
        written["frame_encoder"] = {path.name: file_sha256(path) for path in encoder}
    if subgoal_files or encoder:
        lines = model_record_lines(subgoal_files + encoder)
        header += "".join(f"{line}\n" for line in lines)
    if subgoal_files:
        written["subgoal_model"] = {path.name: file_sha256(path) for path in subgoal_files}
    files = [out, out.with_suffix(".yaml")] + ([targets[1]] if normalization is not None else [])
    with atomic_paths(files) as (policy_tmp, config_tmp, *normalization_tmp):
        save_policy(model, policy_tmp, source)
        config_tmp.write_text(header + yaml.safe_dump(values, sort_keys=False))
        for tmp in normalization_tmp:
            shutil.copyfile(normalization, tmp)
    if normalization is None:
        # An earlier export to this name left statistics this policy does not use.
        targets[1].unlink(missing_ok=True)
    written["config"] = str(out.with_suffix(".yaml"))
    return written


def main(argv: list[str] | None = None) -> int:
    """``python -m src.cli export_policy``, with the project's one error mapping
    (:func:`src.utils.errors.exit_status`), also when called as a function."""
    return exit_status(lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    parser = ArgumentParser(prog="python -m src.cli export_policy", description=__doc__)
    parser.add_argument("--policy", type=Path, required=True, help="a run directory or a .zip")
    parser.add_argument("--out", type=Path, required=True, help="<name>.zip to write")
    parser.add_argument("--config", type=Path | None, default=None, help="the policy's rl config")
    parser.add_argument(
        "--deterministic", type=bool | None, default=None, help="how it acts; default: the run's"
    )
    parser.add_argument(
        "--overwrite", action=ActionYesNo, default=False, help="replace an existing --out"
    )
    args = parser.parse_args(argv)
    written = export_policy(
        args.policy, args.out, args.config, args.deterministic, overwrite=args.overwrite
    )
    print(json.dumps(written))
    return 0
