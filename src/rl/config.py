"""Typed experiment configs for ``python -m src.cli rl``: one YAML file per variant.

A config is a tree of dataclasses parsed by jsonargparse: YAML values and command-line
overrides (``--seed 3 --total_timesteps 200000 --output_dir runs/x --env.kwargs.checkpoint
m.safetensors``) are type-checked, an unknown key is an error, and nothing is ever
``eval``-ed. The env's own kwargs are checked against the env class's signature and
annotations before any env is built, so a typo fails in a second, not after an hour.

A variant file holds only what it changes: its top-level ``base: <file>`` (relative to the
variant's own file) names the config it starts from, which may name its own base; mappings
merge key by key, the variant's value winning, and any other value (a list, a scalar,
``null``) replaces the base's whole. ``base: [<file>, <file>, ...]`` starts from several,
each later one merged over the earlier ones (each over its own bases), the variant over
them all: a variant and an overlay (``configs/rl/overlays/``: a switch that several
variants share, such as the four-task kitchen) without a copy of either. A variant cannot
delete a key of its base, so a base holds only what all its variants share. What a run
saves (``config.yaml``) is the resolved config, with no ``base``: it loads on its own.

A run needs ``--config`` (a bare ``rl`` is refused with an error naming
``--config configs/rl/<variant>.yaml``), and its config a ``variant`` (no default). Why
not defaults equal to the base files instead: the shipped settings then live in one place,
the YAML files (``configs/rl/base/`` and each variant), where a sweep, a fingerprint and
a reader find them; a second copy in the dataclasses would drift again, and could not
equal both bases anyway (PPO's and SAC's differ in envs, policy and threads). The
dataclasses below type the settings; their defaults fill only what a file leaves unset,
and are no variant: a bare run on them would train a DreamerKitchen-v0 agent under
ppo_state's name, into ppo_state's runs/ directory.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml
from jsonargparse import ActionConfigFile, ArgumentParser

from src.kitchen.tasks import validate_tasks
from src.utils.yaml_files import NotAMappingError, load_yaml_naming_the_file

DREAMER_KITCHEN_ID = "DreamerKitchen-v0"
BASE_KEY = "base"
CONFIG_OPTION = "--config"
NO_CONFIG_ERROR = (
    "no --config: name the variant to train, --config configs/rl/<variant>.yaml (e.g. "
    "configs/rl/ppo_state.yaml), or a run's saved config.yaml; a variant's settings are "
    "in its file and its bases (configs/rl/base/), not in built-in defaults"
)
# The paper's multitask set; select it with
# --env.tasks "[microwave, kettle, bottom burner, light switch]"
PAPER_TASKS = ("microwave", "kettle", "bottom burner", "light switch")

ObservationKey = Literal["observation", "achieved_goal", "desired_goal"]
FLAT_OBSERVATION_KEYS: tuple[ObservationKey, ...] = ("observation", "desired_goal")

# Env kwargs that the config sets elsewhere, or that only the training code may set.
_RESERVED_ENV_KWARGS = {
    "tasks_to_complete": "set env.tasks instead",
    "max_episode_steps": "set env.max_episode_steps instead",
    "render_mode": "the evaluation env sets it",
    "predictor": "pass env.kwargs.checkpoint (a file) instead",
    "frame_encoder": "pass env.kwargs.encoder (a file) instead",
    "external_imagination": "make_dreamer_vec_env sets it",
    # The discount lives in one place: the algorithm's own.
    "shaping_gamma": "the training code sets it from ppo.gamma / sac.gamma",
}


@dataclass
class EnvConfig:
    """Which env, its tasks and kwargs, and how it is vectorised and normalised."""

    id: Literal["FrankaKitchen-v1", "DreamerKitchen-v0"] = DREAMER_KITCHEN_ID
    tasks: list[str] = field(default_factory=lambda: ["kettle"])
    max_episode_steps: int = 280
    # Keyword arguments of the env class (DreamerKitchenEnv or FrankaKitchen's KitchenEnv),
    # checked against its signature; override one with --env.kwargs.NAME VALUE.
    kwargs: dict[str, Any] = field(default_factory=dict)
    # "flat": the paper's MLP input, state ++ subgoal frame in [-1, 1] (FlattenGoalObservation);
    # "dict": the raw Dict observation, for MultiInputPolicy and HER.
    observation: Literal["flat", "dict"] = "flat"
    # The Dict keys that make up a flat observation, in order; default (None) is
    # FLAT_OBSERVATION_KEYS, the state ++ the subgoal frame. Ablations drop the subgoal
    # (["observation"]) or show the current frame (["observation", "achieved_goal"]).
    observation_keys: list[ObservationKey] | None = None
    n_envs: int = 1
    vec_env: Literal["dummy", "subproc"] = "dummy"
    # Where DreamerKitchen-v0's subgoals are imagined. "batched": one model in the
    # training process dreams for every env in one batch (BatchedImagination) while the
    # env workers wait; "in_env": each env holds its own copy of the model, so with
    # vec_env "subproc" every worker imagines its own subgoals in parallel with the
    # others (one torch thread each). The evaluation env always imagines "batched".
    imagination: Literal["batched", "in_env"] = "batched"
    normalize: bool = True


@dataclass
class PolicyConfig:
    name: Literal["MlpPolicy", "MultiInputPolicy"] = "MlpPolicy"
    # PPO needs the keys pi and vf, SAC pi and qf.
    net_arch: dict[str, list[int]] = field(
        default_factory=lambda: {"pi": [256, 256], "vf": [256, 256]}
    )
    activation: Literal["tanh", "relu"] = "tanh"
    # "default": SB3's choice (NatureCNN on each image of a Dict, which needs frames of at
    # least 36 px); "flatten": every key flattened into one vector, the paper's MLP input.
    features_extractor: Literal["default", "flatten"] = "default"
    # "bfloat16": the first layer of each MLP (the one that reads the features) multiplies
    # in bfloat16, its weights, gradients and optimizer state staying float32
    # (src/rl/policies.py). For inputs of flattened frames, where that layer holds nearly
    # all of an update's work, on CPUs with bfloat16 matrix units (AMX) or a GPU. "auto":
    # bfloat16 where the device has such units, float32 elsewhere, where bfloat16 is
    # emulated and slower (src/utils/precision.py); the run saves what it chose.
    first_layer_dtype: Literal["auto", "float32", "bfloat16"] = "float32"
    # SAC only. true: the actor's update computes only the gradients it uses (the
    # critic's weights frozen for it; of the critic's input, the actions' columns when
    # its features extractor has no parameters: src/rl/policies.py lean_actor_update).
    # The same updates as SB3's, with fewer products; false: SB3's own computation.
    lean_actor_update: bool = True
    # SB3's policy_kwargs optimizer_kwargs, e.g. {fused: true} for torch's fused Adam.
    optimizer_kwargs: dict[str, Any] = field(default_factory=dict)


@dataclass
class PPOConfig:
    """Defaults are the paper's PPO hyperparameters (docs/design.md)."""

    learning_rate: float = 3e-4
    n_steps: int = 2048
    batch_size: int = 64
    n_epochs: int = 10
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5


@dataclass
class SACConfig:
    learning_rate: float = 3e-4
    buffer_size: int = 1_000_000
    learning_starts: int = 1000
    batch_size: int = 256
    tau: float = 0.005
    gamma: float = 0.99
    train_freq: int = 1
    gradient_steps: int = 1
    # A float, or "auto" / "auto_<initial value>" for SB3's learned temperature. A float
    # given as a string (a command line's, a sweep's override) is read as that float.
    ent_coef: str | float = "auto"
    her: bool = False
    n_sampled_goal: int = 4
    goal_selection_strategy: Literal["future", "final", "episode"] = "future"


@dataclass
class EvalConfig:
    """Evaluation on a separate env, scored by the kitchen's sparse success."""

    # The defaults of this class and of ExperimentConfig are configs/rl/base/common.yaml's,
    # which every shipped variant inherits and which says why (a test holds them equal),
    # so that `rl --help` and a config of one's own without that base get the same grid.
    freq: int = 16_384  # env steps
    episodes: int = 10
    deterministic: bool = True
    # true: each evaluation also plays its episodes (the same initial states) with actions
    # sampled from the policy, as it trains, beside the mean action of deterministic:
    # columns sampled_success_rate and sampled_sparse_return, eval_sampled/* in
    # TensorBoard. It doubles an evaluation's cost.
    sampled: bool = False
    gif_freq: int = 65_536  # env steps between rollout GIFs; 0 turns them off


@dataclass
class ExperimentConfig:
    # The run's name (runs/<variant>/seed<k>/), from its config file: never a default,
    # which would give a run of any settings the directory of a shipped variant.
    variant: str | None = None
    algo: Literal["ppo", "sac"] = "ppo"
    env: EnvConfig = field(default_factory=EnvConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    sac: SACConfig = field(default_factory=SACConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    seed: int = 0
    total_timesteps: int = 150_000
    checkpoint_freq: int = 8192  # env steps
    # Default: runs/<variant>/seed<seed>
    output_dir: str | None = None
    # true: continue from the run's latest checkpoint (weights, optimizer states,
    # VecNormalize statistics, step count) up to total_timesteps, and fail when there is
    # none (a mistyped output_dir must not silently start over); "auto": resume if there is
    # one, else start a new run. The algorithm's hyperparameters must match the checkpoint's.
    resume: bool | Literal["auto"] = False
    progress_bar: bool = True
    torch_threads: int = 1
    device: str = "cpu"

    @property
    def flat_observation_keys(self) -> list[str]:
        """The keys a flat observation is made of (only for a flat DreamerKitchen-v0)."""
        return list(self.env.observation_keys or FLAT_OBSERVATION_KEYS)

    @property
    def run_dir(self) -> Path:
        if self.output_dir is not None:
            return Path(self.output_dir)
        return Path("runs") / self.variant / f"seed{self.seed}"

    @property
    def algo_config(self) -> PPOConfig | SACConfig:
        return self.ppo if self.algo == "ppo" else self.sac


def merge_configs(base: dict[str, Any], variant: dict[str, Any]) -> dict[str, Any]:
    """``variant`` over ``base``: mappings merge key by key, anything else replaces."""
    merged = dict(base)
    for key, value in variant.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = merge_configs(merged[key], value)
        else:
            merged[key] = value
    return merged


def load_composed_config(
    path: str | Path, parser: ArgumentParser, _chain: tuple[Path, ...] = ()
) -> dict[str, Any]:
    """The values of the config file ``path`` over those of its bases: ``base`` names one
    file or a list of them, each resolved through its own bases, later ones merged over
    earlier ones.

    Each file's own keys are checked against ``parser`` on their own, so a misspelt key
    is reported with the file that holds it; a missing base, a base that is not a file
    name (or a list of them), a cycle of bases, and a file with a base but no
    ``variant`` of its own raise ``ValueError`` naming the file.
    """
    path = Path(path)
    resolved = path.resolve()
    if resolved in _chain:
        cycle = " -> ".join(str(file) for file in (*_chain, resolved))
        raise ValueError(f"{_chain[-1]}: its base {path} makes a cycle of bases: {cycle}")
    try:
        values = load_yaml_naming_the_file(path.read_text(), path.name)
    except OSError as error:
        referrer = f"{_chain[-1]}: its base " if _chain else ""
        raise ValueError(f"{referrer}{path}: cannot read the config ({error.strerror})") from error
    except NotAMappingError as error:  # the full path, not the name that marks carry
        raise ValueError(f"{path}: {error.reason}") from None
    except yaml.YAMLError as error:
        raise ValueError(f"{path}: {error}") from error
    if values is None:
        values = {}
    base = values.pop(BASE_KEY, None)
    try:
        parser.parse_object(values, defaults=False)
    except Exception as error:  # jsonargparse's ArgumentError, with its own wording
        raise ValueError(f"{path}: {error}") from error
    if base is None:
        return values
    bases = base_names(base, path)
    if not _chain and "variant" not in values:
        # Else it would take its base's variant, and so its runs' directory.
        raise ValueError(f"{path}: a config that names a {BASE_KEY} must name its own variant")
    composed: dict[str, Any] = {}
    for name in bases:
        base_values = load_composed_config(path.parent / name, parser, (*_chain, resolved))
        composed = merge_configs(composed, base_values)
    return merge_configs(composed, values)


def base_names(base: Any, path: str | Path) -> list[str]:
    """The files that the ``base`` value of the config file ``path`` names, in the order
    they merge (each over the ones before it); ``ValueError`` naming ``path`` for a value
    that is neither a file name nor a non-empty list of them."""
    names = base if isinstance(base, list) else [base]
    if not names or not all(isinstance(name, str) and name for name in names):
        raise ValueError(
            f"{path}: {BASE_KEY} must be a config file name or a list of them, got {base!r}"
        )
    return names


class ComposedConfigFile(ActionConfigFile):
    """``--config FILE``, FILE resolved through its ``base`` chain (load_composed_config)."""

    def __call__(self, parser, cfg, values, option_string=None):
        composed = load_composed_config(values, parser)
        self.apply_config(parser, cfg, self.dest, yaml.safe_dump(composed, sort_keys=False))


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(
        prog="python -m src.cli rl",
        description="Train one SB3 agent from a YAML experiment config.",
        exit_on_error=False,
        # A misspelt key must fail, not expand to the nearest option.
        allow_abbrev=False,
    )
    parser.add_argument(
        "--config",
        action=ComposedConfigFile,
        help="an experiment YAML file; its top-level base: names the file it overrides",
    )
    parser.add_class_arguments(ExperimentConfig)
    return parser


def parse_config(argv: list[str] | None) -> tuple[ExperimentConfig, str]:
    """The validated config and its YAML dump; raises ``ValueError`` naming a bad key,
    or naming ``--config`` when ``argv`` gives none (``--help`` excepted)."""
    options = sys.argv[1:] if argv is None else argv
    named = any(arg == CONFIG_OPTION or arg.startswith(f"{CONFIG_OPTION}=") for arg in options)
    if not named and not any(arg in ("-h", "--help") for arg in options):
        raise ValueError(NO_CONFIG_ERROR)
    parser = build_parser()
    try:
        namespace = parser.parse_args(argv)
    except Exception as error:  # jsonargparse raises ArgumentError and its subclasses
        raise ValueError(str(error)) from error
    namespace.pop("config", None)
    namespace["sac.ent_coef"] = float_if_number(namespace["sac.ent_coef"])
    config = ExperimentConfig(**vars(parser.instantiate(namespace)))
    validate(config)
    return config, parser.dump(namespace, skip_unset=False)


def float_if_number(value: Any) -> Any:
    """A string that reads as a finite float as that float, anything else as it is: the
    ``str`` of ``str | float`` takes a command line's ``--sac.ent_coef 0.1`` as '0.1'."""
    if isinstance(value, str):
        try:
            number = float(value)
        except ValueError:
            return value
        if math.isfinite(number):
            return number
    return value


def valid_sac_ent_coef(value: str | float) -> bool:
    """SB3's ``ent_coef`` forms: a fixed float >= 0, ``'auto'``, or ``'auto_<x>'`` (learned,
    starting at x > 0); checked here because SB3 refuses a bad x only when it builds the
    model."""
    if not isinstance(value, str):
        return value >= 0
    if value == "auto":
        return True
    initial = float_if_number(value.removeprefix("auto_")) if value.startswith("auto_") else None
    return isinstance(initial, float) and initial > 0


def validate(config: ExperimentConfig) -> None:
    """Checks that types alone cannot express; each error names its key."""
    if not config.variant:
        raise ValueError(
            "variant: the config names no variant, the name of its runs (runs/<variant>/); "
            "set variant: <name> in its file"
        )
    env = config.env
    try:
        validate_tasks(env.tasks)
    except ValueError as error:
        raise ValueError(f"env.tasks: {error}") from error
    validate_env_kwargs(env.id, env.kwargs)
    positive = {
        "env.max_episode_steps": env.max_episode_steps,
        "env.n_envs": env.n_envs,
        "total_timesteps": config.total_timesteps,
        "checkpoint_freq": config.checkpoint_freq,
        "eval.freq": config.eval.freq,
        "eval.episodes": config.eval.episodes,
        "torch_threads": config.torch_threads,
    }
    for key, value in positive.items():
        if value < 1:
            raise ValueError(f"{key} must be ≥ 1, got {value}")
    if config.eval.gif_freq < 0:
        raise ValueError(f"eval.gif_freq must be ≥ 0 (0 = no GIFs), got {config.eval.gif_freq}")

    head = "vf" if config.algo == "ppo" else "qf"
    if set(config.policy.net_arch) != {"pi", head}:
        raise ValueError(
            f"policy.net_arch for {config.algo} needs exactly the keys pi and {head}, "
            f"got {sorted(config.policy.net_arch)}"
        )
    dict_obs = env.id == DREAMER_KITCHEN_ID and env.observation == "dict"
    if dict_obs != (config.policy.name == "MultiInputPolicy"):
        raise ValueError(
            f"policy.name {config.policy.name} does not fit env.observation {env.observation!r} "
            f"on {env.id}: Dict observations need MultiInputPolicy, flat ones MlpPolicy"
        )
    if env.observation_keys is not None:
        validate_observation_keys(env)
    if config.eval.sampled and not config.eval.deterministic:
        raise ValueError(
            "eval.sampled adds a sampled-action evaluation beside the mean-action one; with "
            "eval.deterministic false the evaluation samples already: set one of the two"
        )
    validate_algo_ranges(config)
    if config.algo == "ppo":
        if config.ppo.batch_size > config.ppo.n_steps * env.n_envs:
            raise ValueError(
                f"ppo.batch_size {config.ppo.batch_size} exceeds a rollout of "
                f"ppo.n_steps × env.n_envs = {config.ppo.n_steps * env.n_envs} steps"
            )
    else:
        if not valid_sac_ent_coef(config.sac.ent_coef):
            raise ValueError(
                "sac.ent_coef must be a float >= 0, 'auto' or 'auto_<x>' with x > 0, "
                f"got {config.sac.ent_coef!r}"
            )
        if config.sac.her and not dict_obs:
            raise ValueError(
                "sac.her needs the goal-conditioned Dict observation: "
                f"env.id {DREAMER_KITCHEN_ID} with env.observation 'dict'"
            )
        if config.sac.her and not env.kwargs.get("include_achieved_goal", True):
            raise ValueError(
                "sac.her relabels with the achieved goal: leave env.kwargs."
                "include_achieved_goal true"
            )
        if config.sac.her and env.kwargs.get("reward_type") == "shaped":
            raise ValueError(
                "sac.her relabels rewards from (achieved, desired) frames alone, and "
                "env.kwargs.reward_type 'shaped' also needs the previous frame and dream; "
                "use reward_type 'pixel', 'pixel+sparse' or 'sparse' with HER"
            )


def validate_algo_ranges(config: ExperimentConfig) -> None:
    """The algorithm's hyperparameters within the ranges SB3 and torch take, checked here
    so that a bad value is one line naming its key, not torch's ``Invalid learning rate``
    or SB3's assertion from inside the model's construction."""
    if config.algo == "ppo":
        algo, name = config.ppo, "ppo"
        ranges = {
            "learning_rate": (algo.learning_rate > 0, "> 0"),
            "n_steps": (algo.n_steps >= 1, "≥ 1"),
            # SB3 normalises each minibatch's advantages: one sample has no spread.
            "batch_size": (algo.batch_size >= 2, "≥ 2"),
            "n_epochs": (algo.n_epochs >= 1, "≥ 1"),
            "gamma": (0 < algo.gamma <= 1, "in (0, 1]"),
            "gae_lambda": (0 <= algo.gae_lambda <= 1, "in [0, 1]"),
            "clip_range": (algo.clip_range > 0, "> 0"),
            "ent_coef": (algo.ent_coef >= 0, "≥ 0"),
            "vf_coef": (algo.vf_coef >= 0, "≥ 0"),
            "max_grad_norm": (algo.max_grad_norm > 0, "> 0"),
        }
    else:
        algo, name = config.sac, "sac"
        ranges = {
            "learning_rate": (algo.learning_rate > 0, "> 0"),
            "buffer_size": (algo.buffer_size >= 1, "≥ 1"),
            "learning_starts": (algo.learning_starts >= 0, "≥ 0"),
            "batch_size": (algo.batch_size >= 1, "≥ 1"),
            "tau": (0 < algo.tau <= 1, "in (0, 1]"),
            "gamma": (0 < algo.gamma <= 1, "in (0, 1]"),
            "train_freq": (algo.train_freq >= 1, "≥ 1"),
            # SB3's -1: as many gradient steps as env steps in the rollout.
            "gradient_steps": (algo.gradient_steps >= 1 or algo.gradient_steps == -1, "≥ 1 or -1"),
            "n_sampled_goal": (algo.n_sampled_goal >= 1, "≥ 1"),
        }
    for key, (ok, expected) in ranges.items():
        if not ok:
            raise ValueError(f"{name}.{key} must be {expected}, got {getattr(algo, key)!r}")


def validate_observation_keys(env: EnvConfig) -> None:
    """env.observation_keys picks parts of a flat DreamerKitchen-v0 observation that exist."""
    keys = env.observation_keys
    if env.id != DREAMER_KITCHEN_ID or env.observation != "flat":
        raise ValueError(
            f"env.observation_keys applies to env.observation 'flat' on {DREAMER_KITCHEN_ID}, "
            f"not {env.observation!r} on {env.id}"
        )
    if not keys or len(set(keys)) != len(keys):
        raise ValueError(f"env.observation_keys must name distinct keys, got {keys}")
    frames = env.kwargs.get("goal_source") != "none"
    state = env.kwargs.get("include_state", True) or not frames
    achieved = frames and env.kwargs.get("include_achieved_goal", True)
    present = {"observation": state, "achieved_goal": achieved, "desired_goal": frames}
    for key in keys:
        if not present[key]:
            raise ValueError(
                f"env.observation_keys: the env has no {key!r} with env.kwargs "
                f"goal_source={env.kwargs.get('goal_source')!r}, "
                f"include_state={env.kwargs.get('include_state', True)!r}, "
                f"include_achieved_goal={env.kwargs.get('include_achieved_goal', True)!r}"
            )


def env_class(env_id: str) -> type:
    if env_id == DREAMER_KITCHEN_ID:
        from src.envs.dreamer_kitchen import DreamerKitchenEnv

        return DreamerKitchenEnv
    from gymnasium_robotics.envs.franka_kitchen.kitchen_env import KitchenEnv

    return KitchenEnv


def validate_env_kwargs(env_id: str, kwargs: dict[str, Any]) -> None:
    """Each kwarg must be a parameter of the env class, of the annotated type."""
    cls = env_class(env_id)
    parser = ArgumentParser(exit_on_error=False)
    parser.add_class_arguments(cls, skip=set(_RESERVED_ENV_KWARGS))
    for key, value in kwargs.items():
        if key in _RESERVED_ENV_KWARGS:
            raise ValueError(f"env.kwargs.{key} is not allowed: {_RESERVED_ENV_KWARGS[key]}")
        try:
            parser.parse_object({key: value})
        except Exception as error:  # jsonargparse's ArgumentError, with its own wording
            raise ValueError(f"env.kwargs.{key} for {cls.__name__}: {error}") from error
