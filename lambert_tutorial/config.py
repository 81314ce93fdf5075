"""Configuration dataclasses, one per component, with a one-line reason beside every value."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, is_dataclass
from typing import get_args, get_origin, get_type_hints

from lambert_tutorial.envs import FETCH, GOTO_DOOR, GOTO_OBJECT


@dataclass
class BertConfig:
    """The BERT part (paper Table 1 gives d, heads and layers)."""

    d_model: int = 64  # paper Table 1: embedding token size
    n_heads: int = 4  # paper Table 1
    n_layers: int = 3  # paper Table 1
    d_ff: int = 256  # 4 * d_model, the BERT convention (not given in the paper)
    dropout: float = 0.0  # none: dropout noise would leak into the PPO ratio pi_theta / pi_old
    shared_embeddings: bool = False  # True: 'red' and 'color:red', 'door' and 'type:door' share one embedding
    pre_ln: bool = False  # False: BERT's post-LayerNorm blocks; True: LayerNorm before each sublayer (+ a final one)


@dataclass
class CnnGruConfig:
    """The CNN+GRU baseline, sized like rl-starter-files' ACModel with --text."""

    word_dim: int = 32  # rl-starter-files: word embedding size
    text_dim: int = 128  # rl-starter-files: GRU hidden size
    conv_channels: tuple[int, int, int] = (16, 32, 64)  # rl-starter-files' three 2x2 convolutions


@dataclass
class HeadsConfig:
    """Actor and critic MLPs shared by every model (rl-starter-files' sizes)."""

    hidden: int = 64  # one tanh hidden layer, as rl-starter-files' actor and critic


@dataclass
class MaskConfig:
    """Mask prediction (paper sec. 3.2.1)."""

    copies: int = 1  # D, masked copies per sample; the paper leaves D open, 1 keeps the update cost of plain PPO
    rate: float | None = None  # None: P = 1/(2N), 1/(2M) (the paper's formula); 0.05: the "5%" of its prose


@dataclass
class ModelConfig:
    """Which agent, and the sizes of its parts."""

    name: str = "lambert"  # one of agents.MODELS
    bert: BertConfig = field(default_factory=BertConfig)  # lambert and lambert-noml
    cnn_gru: CnnGruConfig = field(default_factory=CnnGruConfig)  # cnn-gru
    heads: HeadsConfig = field(default_factory=HeadsConfig)  # all three: the same actor-critic heads


SETTINGS = ("scratch", "multitask", "transfer")


@dataclass
class EnvConfig:
    """The MiniGrid tasks of each setting (paper sec. 4.1.2), by gymnasium id."""

    scratch: tuple[str, ...] = (GOTO_OBJECT,)  # "learn from scratch at the GoToObject environment"
    multitask: tuple[str, ...] = (FETCH, GOTO_DOOR)  # "multitask learning at the Fetch and GoToDoor environments"
    transfer: tuple[str, ...] = (GOTO_OBJECT,)  # GoToObject again, starting from the multitask model
    # each episode's time limit; None: the task's own (MiniGrid: 5 x size² steps for Fetch and GoToObject, 4 x size²
    # for GoToDoor), which the reward 1 - 0.9 t/max_steps is measured against
    max_steps: int | None = None

    def of(self, setting: str) -> tuple[str, ...]:
        """The env ids of a setting."""
        if setting not in SETTINGS:
            raise ValueError(f"unknown setting {setting!r}; choose from {', '.join(SETTINGS)}")
        return tuple(getattr(self, setting))


@dataclass
class RolloutConfig:
    """Acting: N envs x T steps per update (Algorithm 1, lines 2-3)."""

    n_envs: int = 64  # N; even, so the multitask split is exact, and a wide batch for inference
    n_steps: int = 126  # T; 64 x 126 = 8064, the paper's steps per update (Fig. 4 caption)
    env_processes: str = "auto"  # on | off | auto: one subprocess per env when there are 4+ cores (runtime.py)


@dataclass
class PPOConfig:
    """PPO (paper eq. 2-3 and Table 1) and the optimiser; values the paper leaves open carry a reason."""

    clip_eps: float = 0.2  # paper Table 1: epsilon
    value_coef: float = 0.5  # paper Table 1: c1
    entropy_coef: float = 0.01  # paper Table 1: c2
    gamma: float = 0.99  # not given; the usual discount, and MiniGrid's reward already decays with time
    gae_lambda: float = 0.95  # not given; the PPO paper's and rl-starter-files' value
    epochs: int = 4  # K; not given; rl-starter-files' default (K = 8 reads in half the env steps at twice the cost)
    minibatch_size: int = 144  # B; not given; 8064 / 56: 224 steps per update; the presets take TUNED's per model
    lr: float = 1e-3  # not given; the first sweep's, for every model, tuned on lamBERT alone; the presets take TUNED's
    adam_eps: float = 1e-5  # CleanRL's PPO value; a larger eps damps early Adam steps
    max_grad_norm: float = 0.5  # not given; rl-starter-files' and CleanRL's value
    grad_clip: str = "joint"  # joint: one clip over grad(L_ml + L_ppo), as Algorithm 1 takes L; ppo: grad(L_ppo) alone
    warmup_steps: int = 0  # linear lr warmup over this many gradient steps; 1,000 delayed reading (docs/ablations.md)
    norm_adv: bool = True  # advantages normalised per minibatch (CleanRL); scale-free across tasks
    # How GAE treats MiniGrid's time limit. terminal: a time-out ends the task, worth 0 from there on, as MiniGrid's
    # reward 1 - 0.9 t/max_steps defines it (nothing can be earned after the limit, and evaluation scores it 0) and
    # as torch-ac, the PPO behind rl-starter-files' CNN+GRU, treats it (done = terminated | truncated).
    # bootstrap: V(last observation) stands in for what would follow, as for a cut that is not part of the task;
    # it credits a stalling agent with V(s_T). The first sweep (docs/ablations.md) bootstrapped.
    time_limit: str = "terminal"


GRAD_CLIPS = ("joint", "ppo")
TIME_LIMITS = ("terminal", "bootstrap")
VALUE_HEADS = ("carry", "reset")


@dataclass
class ProbeConfig:
    """The reading probe of the training log: return under true and counterfactual missions (evaluate.py)."""

    every: int = 2  # updates between probes (0: never); a probe costs ~2-3% of an update
    episodes: int = 64  # per probe and mission kind, split over the tasks; a few dozen per task


@dataclass
class GroundingConfig:
    """The probes of grounding.py, on observations of a random walk: how many each reads."""

    sensitivity_observations: int = 320  # evaluate: pi(.|o) with the color word swapped for another color
    recovery_observations: int = 2000  # evaluate: the mask head on the masked color word; a fifth show its object
    attention_observations: int = 1000  # claims: where each head's [CLS] attention peaks (Fig. 6)


@dataclass
class ExperimentConfig:
    """One training run: a setting, a model, a seed, and every component's settings."""

    setting: str = "scratch"  # scratch | multitask | transfer
    seed: int = 0  # python, numpy, torch and masking RNGs; env i starts from seed + i
    preset: str = "small"  # the preset these values came from (quick | small | paper | starter)
    total_steps: int = 806_400  # env steps to train for
    device: str = "auto"  # auto | cpu | cuda
    precision: str = "auto"  # auto | fp32 | bf16: auto is bf16 autocast for lamBERT on cuda, fp32 elsewhere
    # transfer: "carry" the multitask critic with the rest, as the paper carries "the last model learned in the
    # multitask setting"; or "reset" it to a fresh one, since its values were learned on other tasks
    transfer_value_head: str = "carry"
    model: ModelConfig = field(default_factory=ModelConfig)
    envs: EnvConfig = field(default_factory=EnvConfig)
    rollout: RolloutConfig = field(default_factory=RolloutConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    mask: MaskConfig = field(default_factory=MaskConfig)
    probe: ProbeConfig = field(default_factory=ProbeConfig)
    grounding: GroundingConfig = field(default_factory=GroundingConfig)

    @property
    def steps_per_update(self) -> int:
        return self.rollout.n_envs * self.rollout.n_steps

    @property
    def env_ids(self) -> tuple[str, ...]:
        return self.envs.of(self.setting)


def _experiment(setting: str, model: str, seed: int, preset: str, **parts) -> ExperimentConfig:
    """An ExperimentConfig with the model named and the given parts replaced."""
    cfg = ExperimentConfig(setting=setting, seed=seed, preset=preset, model=ModelConfig(name=model), **parts)
    cfg.envs.of(setting)  # validates the setting
    return cfg


def quick(setting: str = "scratch", model: str = "lambert", seed: int = 0) -> ExperimentConfig:
    """Seconds: for tests and the notebooks' quick mode (2 updates of 4 envs x 16 steps)."""
    return _experiment(
        setting, model, seed, "quick", total_steps=128,
        rollout=RolloutConfig(n_envs=4, n_steps=16),  # tiny, so that every CLI path runs in the test suite
        # an untrained agent plays every episode to its time limit (100-180 steps on these tasks): the probes and
        # evaluations of a quick run spent most of its time there
        envs=EnvConfig(max_steps=32),
        ppo=PPOConfig(epochs=2, minibatch_size=32),  # 2 epochs x 2 minibatches: still exercises the update loop
        # on the second update, so that the tests see the probe columns filled; an untrained agent plays to the
        # time limit, so a probe every update would take a third of a quick lamBERT run's time
        probe=ProbeConfig(every=2, episodes=4),
        # the probes on few observations: at the defaults they took most of a quick evaluate
        grounding=GroundingConfig(sensitivity_observations=64, recovery_observations=200, attention_observations=200),
    )


# Each model's lr and minibatch B in the small and paper presets, as the tuning protocol chose them on the small
# multitask setting: one grid, budget and selection rule for all three models (docs/ablations.md, *The fair
# comparison*; `lambert-tutorial tune`). A model that is not in it (one added before it is tuned) keeps PPOConfig's
# values, those the first sweep used for every model (chosen on lamBERT alone).
TUNED = {"lambert": (3e-4, 144), "lambert-noml": (3e-4, 144), "cnn-gru": (1e-3, 144)}


def tuned_ppo(model: str) -> PPOConfig:
    """PPOConfig with `model`'s tuned lr and B (TUNED)."""
    lr, minibatch_size = TUNED.get(model, (PPOConfig.lr, PPOConfig.minibatch_size))
    return PPOConfig(lr=lr, minibatch_size=minibatch_size)


def small(setting: str = "scratch", model: str = "lambert", seed: int = 0) -> ExperimentConfig:
    """A reduced reproduction of every figure that a 2-core CPU finishes (docs/design.md, *Presets*, has its duration)."""
    return _experiment(setting, model, seed, "small", total_steps=SMALL_STEPS[setting], ppo=tuned_ppo(model))


def paper(setting: str = "scratch", model: str = "lambert", seed: int = 0) -> ExperimentConfig:
    """The paper's scale, for a GPU machine."""
    envs = EnvConfig(
        scratch=(GOTO_OBJECT,),  # MiniGrid's GoToObject default (6x6, 2 objects)
        multitask=("MiniGrid-Fetch-8x8-N3-v0", GOTO_DOOR),  # FetchEnv's default size (8x8, 3 objects)
        transfer=(GOTO_OBJECT,),
    )
    return _experiment(setting, model, seed, "paper", total_steps=PAPER_STEPS, envs=envs, ppo=tuned_ppo(model))


# The decisive paired experiment (docs/decisive.md): lamBERT against w/o ML where the returns leave room above.
# Its candidate tasks and the rule by which its one-pair pilot picks among them were fixed in that doc before the
# pilot ran; DECISIVE_TASKS names the pick.
DECISIVE_CANDIDATES = {
    "paper": ("MiniGrid-Fetch-8x8-N3-v0", GOTO_DOOR),  # the paper preset's multitask tasks
    "harder": ("MiniGrid-Fetch-8x8-N3-v0", "MiniGrid-GoToDoor-8x8-v0"),  # if the pilot's pair ends above 0.9
    "easier": ("MiniGrid-Fetch-6x6-N2-v0", "MiniGrid-GoToDoor-6x6-v0"),  # if it ends below 0.4
}
DECISIVE_TASKS = "paper"  # the pilot kept them: its pair at 0.53 and 0.66 over 600–800k steps (docs/decisive.md)
DECISIVE_SEEDS = tuple(range(8))  # its pairs, fixed before the pilot; its verdict reads all eight
PLANNED_SEEDS = {"decisive": DECISIVE_SEEDS}  # presets whose design fixed their seeds: fewer in is an interim look


def decisive(setting: str = "multitask", model: str = "lambert", seed: int = 0) -> ExperimentConfig:
    """The small preset (budgets, tuned values) on the decisive experiment's multitask tasks; transfer to
    GoToObject as in every preset."""
    envs = EnvConfig(multitask=DECISIVE_CANDIDATES[DECISIVE_TASKS])
    return _experiment(setting, model, seed, "decisive", total_steps=SMALL_STEPS[setting], envs=envs,
                       ppo=tuned_ppo(model))


def starter(setting: str = "scratch", model: str = "cnn-gru", seed: int = 0) -> ExperimentConfig:
    """rl-starter-files' PPO defaults (16 x 128 frames, 4 epochs, batch 256, lr 1e-3), for comparisons with it."""
    return _experiment(
        setting, model, seed, "starter", total_steps=600_000,
        rollout=RolloutConfig(n_envs=16, n_steps=128),
        ppo=PPOConfig(epochs=4, minibatch_size=256, lr=1e-3, adam_eps=1e-8, norm_adv=False),
    )


PRESETS = {"quick": quick, "small": small, "paper": paper, "decisive": decisive, "starter": starter}
# Steps per run of the small preset, sized from measured CPU throughput (docs/design.md, *Presets*): lamBERT (B = 144) trains
# at ~105 env steps/s in each of two one-thread jobs on 2 cores (AMD EPYC), so 175 updates per model and seed take
# ~3.7 h and the whole `reproduce --preset small --jobs 2` (3 settings x 3 models x 3 seeds) about 12 hours.
SMALL_STEPS = {"scratch": 403_200, "multitask": 806_400, "transfer": 201_600}  # multitask: the paper's 600-800k
PAPER_STEPS = 4_032_000  # not given in the paper; 500 updates of 8064 steps


def preset_config(preset: str, setting: str, model: str, seed: int) -> ExperimentConfig:
    """The config of a preset, with clear errors for unknown names."""
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose from {', '.join(PRESETS)}")
    return PRESETS[preset](setting, model, seed)


def _parse_value(text: str, hint, name: str):
    """A command-line value as the field's type; ValueError naming the field and the value.

    Ours rather than tyro's or dacite's: `--set section.field=value` rides on the argparse CLI the contract keeps,
    and a bad name or value is one line naming it (tyro would own the whole command line; dacite reads dicts, not
    strings)."""
    try:
        if hint is bool:
            if text.lower() not in ("true", "false", "1", "0"):
                raise ValueError
            return text.lower() in ("true", "1")
        if get_origin(hint) is tuple:  # comma-separated, each of the tuple's element type
            return tuple(get_args(hint)[0](v) for v in text.split(","))
        if hint in (float | None, int | None):
            return None if text.lower() == "none" else get_args(hint)[0](text)
        return hint(text)
    except ValueError:
        raise ValueError(f"--set {name}={text}: not a valid {getattr(hint, '__name__', hint)}") from None


def apply_override(cfg: ExperimentConfig, assignment: str) -> None:
    """Set one field from 'section.field=value' (e.g. 'ppo.lr=1e-3'), checked against the dataclasses."""
    name, sep, text = assignment.partition("=")
    if not sep:
        raise ValueError(f"--set {assignment!r}: expected section.field=value, e.g. ppo.lr=1e-3")
    *path, leaf = name.strip().split(".")
    target = cfg
    for part in path:
        child = getattr(target, part, None)
        if not is_dataclass(child):
            raise ValueError(f"--set {name}: {part!r} is not a config section")
        target = child
    hints = get_type_hints(type(target))
    if leaf not in hints or is_dataclass(hints[leaf]):
        known = ", ".join(f.name for f in fields(target) if not is_dataclass(hints[f.name]))
        raise ValueError(f"--set {name}: unknown field {leaf!r}; {type(target).__name__} has {known}")
    setattr(target, leaf, _parse_value(text.strip(), hints[leaf], name))


# Fields added after runs were trained without them, and the behaviour those runs had: a config.json that lacks the
# field reads as that, not as today's default (a resumed run keeps its semantics, a shipped run is described as run).
BEFORE_ITS_FIELD = {("PPOConfig", "time_limit"): "bootstrap"}


def to_dict(cfg: ExperimentConfig) -> dict:
    """Plain dict for config.json."""
    return asdict(cfg)


def from_dict(data: dict, cls: type = ExperimentConfig):
    """Rebuild a (nested) config dataclass from `to_dict`'s output, e.g. a run's config.json."""
    hints = get_type_hints(cls)
    kwargs = {}
    for f in fields(cls):
        if f.name not in data:
            if (cls.__name__, f.name) in BEFORE_ITS_FIELD:  # a config.json older than the field ran the old way
                kwargs[f.name] = BEFORE_ITS_FIELD[cls.__name__, f.name]
            continue
        value, hint = data[f.name], hints[f.name]
        if is_dataclass(hint):
            value = from_dict(value, hint)
        elif get_origin(hint) is tuple:
            value = tuple(value)
        kwargs[f.name] = value
    unknown = set(data) - {f.name for f in fields(cls)}
    if unknown:
        raise ValueError(f"unknown {cls.__name__} fields: {', '.join(sorted(unknown))}")
    return cls(**kwargs)
