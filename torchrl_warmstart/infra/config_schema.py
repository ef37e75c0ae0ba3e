"""Structured configs: the generic groups as dataclasses, their defaults written once here.

Registered in Hydra's ConfigStore under their group names (``loss/ddpg_dagger``,
``buffer/gated``, ``collector/default``, ``bc/default``, ``policy/mlp``, ``logger/<backend>``,
``eval/default``), so that ``conf/train.yaml``'s defaults list composes them like YAML
files and every key is typed. The problem-owned groups (``env``, ``solver``, ``expert``)
are validated by their problem (:mod:`torchrl_warmstart.problems`).

:func:`validate_structure` merges a composed config into :class:`TrainConfig`: an unknown
key (``+bogus_key=1``), a wrong type (``env.train_tracks=generated_0``, a string where a
list is needed) or a value out of range fails at start-up with a
:class:`~torchrl_warmstart.infra.errors.ConfigError` naming the key and what is allowed.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

from omegaconf import MISSING, DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from torchrl_warmstart.infra.errors import ConfigError

__all__ = ["DataConfig", "PolicyConfig", "LossConfig", "BufferConfig", "CollectorConfig",
           "BCConfig", "LoggerConfig", "AblationConfig", "EvalConfig", "TrainConfig",
           "register_configs", "validate_structure", "LOGGER_BACKENDS", "REMOVED_KEYS"]

LOGGER_BACKENDS = ("csv", "tensorboard", "wandb", "none")
#: keys that no longer exist, and what to do instead (named when they are passed)
REMOVED_KEYS = {
    "device": ("the top-level `device` key was removed: it was never read. Training runs "
               "on the CPU (the MPC solves dominate and are numpy/Fortran; the policy is a "
               "small MLP). MPPI solves run on CUDA with solver.device=auto / "
               "expert.device=auto (navigation); drop device=..."),
}


@dataclass
class SlurmConfig:
    """submitit's AutoExecutor settings for ``data.executor=submitit`` (``n_workers`` = jobs
    running at once)."""

    #: null: SLURM when sbatch is found, else local processes; slurm | local | debug
    cluster: Optional[str] = None
    #: job files and logs; null: <data dir>/submitit
    folder: Optional[str] = None
    timeout_min: int = 120
    cpus_per_task: int = 1
    mem_gb: float = 4
    partition: Optional[str] = None
    additional_parameters: dict = field(default_factory=dict)


@dataclass
class DataConfig:
    """Expert data (Algorithm 1), shared by every run with the same data settings (keyed by
    a hash) so that an ablation multirun collects it once; writes are atomic and resumable.
    Where the shards run does not change their bytes (docs/guide.md "Scale out and deploy")."""

    num_pairs: int = 20000
    shard_size: int = 500
    n_workers: int = 2
    #: the data seed (independent of the run seed, so ablations share the data)
    seed: int = 0
    dir: str = "${oc.env:HOME}/.cache/torchrl_warmstart/expert"
    #: local (loky processes) | ray (pip install -e .[ray]) | submitit (.[slurm])
    executor: str = "local"
    #: ray: a running cluster ("auto", "ray://head:10001"); null: a local one
    ray_address: Optional[str] = None
    slurm: SlurmConfig = field(default_factory=SlurmConfig)
    #: wait for another collection into the same dir (null: wait; 0: refuse)
    lock_timeout_s: Optional[float] = None


@dataclass
class PolicyConfig:
    """Warm-start policy: observation -> H x controls, tanh-squashed into the bounds."""

    hidden: list[int] = field(default_factory=lambda: [256, 256])
    critic_hidden: list[int] = field(default_factory=lambda: [256, 256])
    #: the policy also sees the previous MPC solution (shifted) and outputs a correction
    #: to it (learning/policy.py WarmStartMLP(residual=True)); starts as the previous plan
    residual: bool = False


@dataclass
class LossConfig:
    """``L = lambda * L_actor(DDPG) + (1 - lambda) * L_imitation(gated DAgger)``.

    ``lambda_`` weighs the Q-normalized DDPG actor loss (O(1)) against the imitation MSE,
    a mean over the guess entries (O(0.01)). At 0.5 the actor term dominated and
    fine-tuning drove the BC policy's guesses off (plan |xte| 0.8 -> 3-4 m on the training
    tracks, DAgger queries 25% -> 90%); 0.02 gives the two terms comparable per-entry
    weight (TD3+BC sums the squared error over action entries) and kept the guesses at BC
    quality (chosen on the training tracks only). The ablations override it
    (``no_dagger``: 1.0, DAgger off). The gate's threshold is the problem's
    (``expert.gate_threshold``, in the problem's quality unit).
    """

    #: short credit horizon: a guess mostly affects its own solve
    gamma: float = 0.9
    #: SoftUpdate of the target networks
    tau: float = 0.005
    #: gentle: fine-tuning a BC policy, not learning from scratch
    actor_lr: float = 3.0e-5
    critic_lr: float = 1.0e-3
    loss_function: str = "l2"
    #: actor loss -Q / mean|Q| (TD3+BC) so that lambda balances like-scaled terms
    normalize_q: bool = True
    lambda_: float = 0.02
    #: query the expert on poor guesses (the gated DAgger loss); off: no labels at all
    dagger: bool = True
    #: what the actor minimizes: ``critic`` (the paper's DDPG: -Q of the guess, the rows
    #: above) or ``cost`` (the solver's own plan cost of the guess, differentiated through
    #: the problem's plan cost, learning/plan_cost_loss.py; no critic is trained)
    actor_objective: str = "critic"
    #: cost objective: weight of the cost term against the gated imitation term (1: cost only)
    cost_lambda: float = 0.5
    #: cost objective: log(J + cost_eps) (``log``) or J / (J_expert + cost_eps) (``ratio``:
    #: needs the expert's cost at every state, which the fine-tuning buffer does not hold, so
    #: train refuses it at start-up; PlanCostLoss takes it on batches that carry the cost)
    cost_transform: str = "log"
    cost_eps: float = 0.01
    #: cost objective: weight of the guess's plan quality (navigation: obstacle + border cost)
    #: added outside the log, where its gradient is not divided by J (0: the log alone)
    cost_quality_weight: float = 0.0
    #: cost objective: the actor's Adam step
    cost_lr: float = 1.0e-4

    def __post_init__(self) -> None:
        if not 0.0 <= float(self.lambda_) <= 1.0:
            raise ConfigError(f"loss.lambda_={self.lambda_} must lie in [0, 1]")
        if self.actor_objective not in ("critic", "cost"):
            raise ConfigError(f"loss.actor_objective={self.actor_objective!r}; choose critic or cost")
        if not 0.0 <= float(self.cost_lambda) <= 1.0:
            raise ConfigError(f"loss.cost_lambda={self.cost_lambda} must lie in [0, 1]")
        if self.cost_transform not in ("log", "ratio"):
            raise ConfigError(f"loss.cost_transform={self.cost_transform!r}; choose log or ratio")
        if not float(self.cost_eps) > 0 or not float(self.cost_lr) > 0:
            raise ConfigError(f"loss.cost_eps={self.cost_eps} and loss.cost_lr={self.cost_lr} "
                              "must be > 0")
        if not float(self.cost_quality_weight) >= 0:
            raise ConfigError(f"loss.cost_quality_weight={self.cost_quality_weight} must be >= 0 "
                              "(0: the log of the plan cost alone)")
        if self.loss_function not in ("l1", "l2", "smooth_l1"):
            raise ConfigError(f"loss.loss_function={self.loss_function!r}; choose l1, l2 or smooth_l1")


@dataclass
class BufferConfig:
    """One replay buffer; every entry carries ("expert","solution") and the ("expert","valid") mask."""

    capacity: int = 100000
    batch_size: int = 256
    #: LazyMemmapStorage there when set (large buffers)
    scratch_dir: Optional[str] = None


@dataclass
class CollectorConfig:
    """Fine-tuning collection (each frame is a real MPC solve)."""

    frames_per_batch: int = 250
    total_frames: int = 10000
    #: gradient updates per collected frame
    utd_ratio: float = 0.5
    #: the BC policy explores from the start
    init_random_frames: int = 0
    #: critic-only updates first: an untrained critic's gradient wrecks the BC actor
    critic_warmup_frames: int = 2000
    #: random-start segments of the training scenes
    max_episode_steps: int = 1000
    #: Gaussian noise on the guess, in units of the control bounds
    exploration_sigma_init: float = 0.05
    exploration_sigma_end: float = 0.01
    #: updates between fine-tuning checkpoints
    checkpoint_every: int = 500
    #: collector processes (TorchRL's multi-process collector when > 1)
    num_workers: int = 1
    #: with several workers: synchronous batches (False: workers collect while the learner updates)
    sync: bool = True


@dataclass
class BCConfig:
    """Behaviour cloning (MSE on the expert's solutions) with a validation split."""

    epochs: int = 60
    batch_size: int = 256
    lr: float = 1.0e-3
    val_fraction: float = 0.1

    def __post_init__(self) -> None:
        if not 0.0 <= float(self.val_fraction) < 1.0:
            raise ConfigError(f"bc.val_fraction={self.val_fraction} must lie in [0, 1)")


@dataclass
class LoggerConfig:
    """Dashboards: csv (default), tensorboard, wandb (offline unless ``mode=online``), none."""

    backend: str = "csv"
    #: wandb only: online needs a login and network; `wandb sync` uploads later
    mode: str = "offline"
    project: str = "torchrl_warmstart"
    #: wandb only: the run group (null: the exp_name, so a multirun's jobs share one)
    group: Optional[str] = None

    def __post_init__(self) -> None:
        if self.backend not in LOGGER_BACKENDS:
            raise ConfigError(f"logger.backend={self.backend!r}; choose one of {LOGGER_BACKENDS}")


@dataclass
class AblationConfig:
    """Which phases run (the ablation group also sets ``loss.lambda_`` / ``loss.dagger``)."""

    name: str = "full"
    bc: bool = True
    rl: bool = True
    #: no_bc: extra RL time equal to the expert data-collection time (as in the paper)
    extra_rl_time_from_collection: bool = False
    #: evaluate the baselines too (default: only in the `full` run)
    eval_baselines: Optional[bool] = None

    def __post_init__(self) -> None:
        if not self.bc and not self.rl:
            raise ConfigError("ablation with bc=false and rl=false trains nothing")


@dataclass
class EvalConfig:
    """Evaluation after training: full episodes with the learned warm start (and baselines)."""

    #: training / zero-shot scene names (null: the problem's own train / test scenes)
    scenes: Any = None
    zero_shot_scenes: Any = None
    #: deprecated names of ``scenes`` / ``zero_shot_scenes`` (still accepted, with a warning)
    tracks: Any = None
    zero_shot_tracks: Any = None
    caps: Any = field(default_factory=lambda: [100])
    #: plant-noise seeds of the evaluation episodes: the run seed
    seeds: Any = field(default_factory=lambda: ["${seed}"])
    baselines: Any = field(default_factory=lambda: ["zeros", "previous"])
    max_steps: Optional[int] = None


@dataclass
class TrainConfig:
    """The whole ``python -m torchrl_warmstart.train`` config (what :func:`validate_structure`
    checks); ``env``, ``solver`` and ``expert`` are the problem's groups."""

    env: Any = MISSING
    solver: Any = MISSING
    expert: Any = MISSING
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    buffer: BufferConfig = field(default_factory=BufferConfig)
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    bc: BCConfig = field(default_factory=BCConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    ablation: AblationConfig = field(default_factory=AblationConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    data: DataConfig = field(default_factory=DataConfig)
    exp_name: str = "default"
    seed: int = 0
    resume: bool = False
    overwrite: bool = False
    fork: bool = False
    threads: int = 1
    progress_bar: bool = True


_GROUPS = {"policy": {"mlp": PolicyConfig}, "loss": {"ddpg_dagger": LossConfig},
           "buffer": {"gated": BufferConfig}, "collector": {"default": CollectorConfig},
           "bc": {"default": BCConfig}, "eval": {"default": EvalConfig},
           "data": {"default": DataConfig},
           "logger": {b: LoggerConfig(backend=b) for b in LOGGER_BACKENDS}}
_registered = False


def register_configs() -> None:
    """Registers the generic groups in Hydra's ConfigStore (idempotent)."""
    global _registered
    if _registered:
        return
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    for group, options in _GROUPS.items():
        for name, node in options.items():
            cs.store(group=group, name=name, node=node)
    _registered = True


def validate_structure(cfg: Any) -> dict:
    """Checks a composed train config against :class:`TrainConfig`; returns it as a dict.

    Raises:
        ConfigError: naming the unknown key, the wrongly typed value, or the bad value.

    Examples:
        >>> validate_structure({"env": {}, "solver": {}, "expert": {}, "bogus_key": 1})
        Traceback (most recent call last):
        ...
        torchrl_warmstart.infra.errors.ConfigError: unknown config key 'bogus_key' ...
    """
    for key, why in REMOVED_KEYS.items():  # named with the reason, not as an unknown key
        if key in cfg:
            raise ConfigError(f"{key}={cfg[key]!r}: {why}")
    try:
        # plain values: a composed node keeps its own (possibly unstructured) flags
        node = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True)
                                if isinstance(cfg, DictConfig) else dict(cfg))
        merged = OmegaConf.merge(OmegaConf.structured(TrainConfig), node)
        OmegaConf.to_object(merged)  # runs the __post_init__ checks
    except ConfigError:
        raise
    except OmegaConfBaseException as err:
        key = getattr(err, "full_key", None) or "?"
        msg = str(err).split("\n")[0]
        if "not in" in msg and "Key" in msg:
            parent = key.rsplit(".", 1)[0] if "." in key else None
            allowed = _allowed(parent)
            raise ConfigError(f"unknown config key '{key}' ({msg}); allowed keys"
                              f"{' in ' + parent if parent else ''}: {allowed}") from err
        raise ConfigError(f"config key '{key}': {msg}") from err
    return OmegaConf.to_container(merged, resolve=True)  # type: ignore[return-value]


def _allowed(parent: str | None) -> list[str]:
    from dataclasses import fields

    cls: Any = TrainConfig
    for part in (parent.split(".") if parent else []):
        f = {x.name: x for x in fields(cls)}.get(part)
        if f is None or not hasattr(f.default_factory, "__call__"):
            return []
        cls = type(f.default_factory())  # type: ignore[misc]
    return sorted(x.name for x in fields(cls))
