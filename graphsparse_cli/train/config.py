"""Training configuration: PPO hyperparameters, the run, and the presets (docs/rules.md §6, Table II).

Presets
-------
``paper``  Table II exactly: the 117 M-parameter agent, 10^6 timesteps, updates every 2048
           timesteps. A GPU job.
``cpu``    Scaled down so that a useful run fits in about two hours on a 2-core laptop: a
           0.9 M-parameter agent (d_model 64, 2 layers, 4 heads of 16, FF 128, memory 100,
           d_comp 8, MLP [256, 256]), the same K = 32 components and lambda_w, updates every
           1024 timesteps in 8 minibatches of 128, 3 x 10^5 timesteps, learning rate 3e-4 (at
           Table II's 1e-4 the mean action did not move off its start in a run of this size);
           every other PPO setting is Table II's.
``tiny``   Seconds, for tests: a 16-wide one-layer agent on 10-move episodes.

Every field can be overridden from a TOML file (sections ``[agent]``, ``[ppo]``, ``[run]``,
``[sim]``) and then from ``--set section.field=value``; the resolved config is saved with the
run. ``[sim]`` holds the simulation rules (docs/rules.md §0, :class:`graphsparse_cli.config.Rules`): the
``paper`` profile by default (``gsparse train --rules clean`` for the v1 rules). A saved config
without it comes from before the profiles existed; graphsparse 0.1.0 is the last release that
reads it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from graphsparse_cli.agent.config import AgentConfig, require_positive_fields
from graphsparse_cli.config import PROFILES, Density, Rules, rules_from_dict
from graphsparse_cli.train.reward import REWARDS, PotentialReward, Reward, TrainingReward

#: The node head's imitation teachers (``run.imitate_teacher``): the zero-training rules whose
#: choice :func:`graphsparse_cli.train.imitation.teacher_keys` hands to the environments.
IMITATION_TEACHERS = ("frontier", "tips", "tipsdest")

#: ppo.reward_norm: the authors' online normalisation, or none (the rewards as they are).
REWARD_NORMS = ("welford", "none")
#: ppo.node_ratio: the node head's PPO ratio, of the whole draw or per patch (PPOConfig).
NODE_RATIOS = ("patch", "joint")
#: ppo.advantage: GAE against the critic, or the episode's return against the teacher's (PPOConfig).
ADVANTAGES = ("gae", "teacher")


@dataclass(frozen=True)
class PPOConfig:
    """PPO + GAE; defaults are Table II and the authors' extras (docs/rules.md §6).

    anneal_lr, lr_end_frac : the learning rate falls linearly over the run from
        ``learning_rate`` to ``lr_end_frac`` times it (the authors': half).
    critic_only_updates : the first this many updates train the critic alone (the authors'
        warm-up: Table II's 15 counts PPO iterations).
    reward_norm : ``welford``: every training reward is normalised online
        (:mod:`graphsparse_cli.train.welford`), as the authors' trainer does.
    warmup_episodes, warmup_value_epochs : this project's earlier warm-up (0 = off, the
        default): play that many episodes first, divide every reward by the std of their
        discounted returns and fit the critic to them; runs saved before the authors' rules
        carry 15.
    node_ratio : the node head's PPO ratio (issue 18, our rule): ``joint`` = one ratio per state,
        of the whole draw's Plackett-Luce probability (a product over some hundred patches,
        so a small step moves it far: 25-55 % of the samples clipped, measured); ``patch`` =
        one ratio per patch that deletes, each clipped on its own with the state's advantage
        (a factorised action's usual PPO). Runs saved before it existed: ``joint``.
    advantage : ``gae`` (the default): GAE against the critic. ``teacher`` (issue 31, our
        rule): every timestep of an episode on world w gets the advantage (the episode's return
        - the return of the teacher pruner ``run.imitate_teacher`` on world w, under the same
        simulation and the same reward, both before any normalisation), normalised per
        minibatch as GAE's are (``norm_adv``). The teacher plays each world once (cached by
        world seed), in the environments' workers after the rollout. An episode that the
        rollout's end cuts has no return yet: its timesteps in that rollout are left out of the
        update (policy and critic); when it ends in a later rollout, its timesteps there get
        the whole episode's advantage. The critic's loss stays as it is, on the GAE returns of
        the samples kept, so that ``gae`` can take over from the same weights; the policy's
        gradient does not read the critic. Runs saved before it existed: ``gae``.
    temperature : the node head's rollout draws are ``scores + temperature x Gumbel``, a
        Plackett-Luce draw over ``scores / temperature``, and PPO's log-probabilities are
        those of that tempered distribution (the ratio stays one distribution's); finite and
        > 0, 1 = untempered (the default, and runs saved before it existed). Validation and
        evaluation are greedy at any temperature; imitation fits the untempered scores.

    Under the potential reward (``run.reward = potential``), ``reward_norm = welford`` divides
    by the running std without subtracting the running mean
    (:attr:`~graphsparse_cli.train.reward.PotentialReward.centred`): a subtracted mean is a
    per-timestep constant, the term that reward leaves out. The teacher advantage does not
    read the normalisation at all.
    """

    learning_rate: float = 1e-4
    anneal_lr: bool = True
    lr_end_frac: float = 0.5
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_coef: float = 0.1
    clip_vloss: bool = True
    vf_coef: float = 0.5
    ent_coef: float = 5e-4
    max_grad_norm: float = 0.5
    adam_eps: float = 1e-5
    update_timesteps: int = 2048
    epochs: int = 4
    minibatches: int = 16
    target_kl: float | None = 0.08
    norm_adv: bool = True
    warmup_episodes: int = 0
    warmup_value_epochs: int = 4
    critic_only_updates: int = 15
    reward_norm: str = "welford"
    node_ratio: str = "patch"
    advantage: str = "gae"
    temperature: float = 1.0

    def __post_init__(self) -> None:
        if self.advantage not in ADVANTAGES:
            raise ValueError(f"ppo.advantage takes one of {', '.join(ADVANTAGES)}, got {self.advantage!r}")
        if not 0.0 < self.temperature < math.inf:
            raise ValueError(f"ppo.temperature must be a finite number > 0, got {self.temperature}")
        if self.node_ratio not in NODE_RATIOS:
            raise ValueError(f"ppo.node_ratio takes one of {', '.join(NODE_RATIOS)}, got {self.node_ratio!r}")
        require_positive_fields(self, "ppo", ("update_timesteps", "epochs", "minibatches"))
        if self.learning_rate <= 0:
            raise ValueError(f"ppo.learning_rate must be > 0, got {self.learning_rate}")
        for name in ("gamma", "gae_lambda"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"ppo.{name} must be in [0, 1], got {getattr(self, name)}")
        if self.update_timesteps % self.minibatches:
            raise ValueError(f"ppo.minibatches {self.minibatches} must divide ppo.update_timesteps {self.update_timesteps}")
        if self.warmup_episodes < 0 or self.warmup_value_epochs < 0 or self.critic_only_updates < 0:
            raise ValueError("ppo.warmup_episodes, ppo.warmup_value_epochs and ppo.critic_only_updates must be >= 0")
        if not 0.0 <= self.lr_end_frac <= 1.0:
            raise ValueError(f"ppo.lr_end_frac must be in [0, 1], got {self.lr_end_frac}")
        if self.reward_norm not in REWARD_NORMS:
            raise ValueError(f"ppo.reward_norm takes one of {', '.join(REWARD_NORMS)}, got {self.reward_norm!r}")


@dataclass(frozen=True)
class RunConfig:
    """The training run: data, budget, reward and bookkeeping.

    Training worlds are drawn at random (from ``seed``) in ``[TRAIN_SEED_BASE, TRAIN_SEED_END)``; the
    held-out evaluation worlds that pick the best checkpoint are ``VALIDATION_SEED_BASE + i``.
    Both lie far above the seeds ``gsparse eval`` and ``gsparse sweep`` use by default
    (0 .. n - 1), so the reported numbers are on worlds training never saw nor selected on.

    The reward (:mod:`graphsparse_cli.train.reward`): ``reward = paper`` (the default) reads
    ``gain_coef``, ``lambda_a``, ``lambda_b`` and ``reward_constant``; ``reward = potential``
    (issue 31, our rule) reads ``potential_scale`` (Phi per pp of coverage),
    ``potential_gamma`` (the shaping discount; 1: the undiscounted return is the coverage
    gained, in pp x scale) and ``potential_lambda_a`` (the attempts term, 0 = off). Runs saved
    before these fields existed: ``paper``.
    """

    timesteps: int = 1_000_000
    density: Density = Density.dense
    moves: int = 100
    envs: int = 8
    seed: int = 1
    gain_coef: float = Reward.gain_coef
    lambda_a: float = Reward.lambda_a
    lambda_b: float = Reward.lambda_b
    reward_constant: float = Reward.constant
    reward: str = "paper"
    potential_scale: float = PotentialReward.scale
    potential_gamma: float = PotentialReward.gamma
    potential_lambda_a: float = PotentialReward.lambda_a
    eval_every: int = 10
    eval_episodes: int = 32
    checkpoint_every: int = 1
    #: Every ``keep_every`` updates also keep the model weights as ``update<N>.pt`` (0 = off;
    #: our rule): the candidates to pick from on validation worlds (``gsparse eval --seed`` at
    #: the validation base, docs/findings.md) once the run has moved on.
    keep_every: int = 0
    #: The node head's warm start (issue 18, our rule; 0 = off): the first ``imitate_updates``
    #: updates let the teacher pruner (``imitate_teacher``) act and fit the head to its draws (behaviour
    #: cloning, :func:`graphsparse_cli.train.ppo.imitation_update`) and the critic to the
    #: returns of those rollouts; PPO takes over after them.
    imitate_updates: int = 0
    #: Whose choice the warm start imitates, and whose return on the same world the teacher
    #: advantage (``ppo.advantage = teacher``) is measured against: ``frontier``, ``tips`` or
    #: ``tipsdest`` (:data:`IMITATION_TEACHERS`; runs saved before the field read frontier).
    imitate_teacher: str = "frontier"
    #: A checkpoint whose model weights start the run instead of a fresh initialisation ("" =
    #: fresh; our rule): e.g. a clone to imitate for longer, or a run to continue under another
    #: config. Only the weights are read (not the optimizer, the counters or the environments);
    #: its agent settings must equal this run's. ``initial.pt`` then holds those weights.
    init_from: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "density", Density(self.density))
        if self.keep_every < 0:
            raise ValueError(f"run.keep_every must be >= 0 (0 = off), got {self.keep_every}")
        if self.imitate_updates < 0:
            raise ValueError(f"run.imitate_updates must be >= 0, got {self.imitate_updates}")
        if self.imitate_teacher not in IMITATION_TEACHERS:
            raise ValueError(f"run.imitate_teacher takes one of {', '.join(IMITATION_TEACHERS)}, got {self.imitate_teacher!r}")
        require_positive_fields(self, "run", ("timesteps", "moves", "envs", "eval_every", "eval_episodes", "checkpoint_every"))
        if self.seed < 0:
            raise ValueError(f"run.seed must be >= 0, got {self.seed}")
        if self.reward not in REWARDS:
            raise ValueError(f"run.reward takes one of {', '.join(REWARDS)}, got {self.reward!r}")
        if not self.potential_scale > 0:
            raise ValueError(f"run.potential_scale must be > 0, got {self.potential_scale}")
        if not 0.0 <= self.potential_gamma <= 1.0:
            raise ValueError(f"run.potential_gamma must be in [0, 1], got {self.potential_gamma}")

    def make_reward(self) -> TrainingReward:
        """The reward ``reward`` names, with this run's coefficients."""
        if self.reward == "potential":
            return PotentialReward(self.potential_scale, self.potential_gamma, self.potential_lambda_a)
        return Reward(self.gain_coef, self.lambda_a, self.lambda_b, self.reward_constant)


#: What the training fields added with the authors' actor were before they existed (runs
#: saved then: no constant, no normalisation, no critic-only updates, the rate annealed to 0).
#: A field whose default is what runs did before it existed needs no entry (run.reward,
#: run.potential_*, ppo.advantage, ppo.temperature: the defaults are the earlier behaviour).
BEFORE_PPO: dict[str, object] = {"lr_end_frac": 0.0, "critic_only_updates": 0, "reward_norm": "none", "node_ratio": "joint"}
BEFORE_RUN: dict[str, object] = {"reward_constant": 0.0}


@dataclass(frozen=True)
class TrainConfig:
    preset: str
    agent: AgentConfig = field(default_factory=AgentConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    run: RunConfig = field(default_factory=RunConfig)
    sim: Rules = field(default_factory=Rules)

    def __post_init__(self) -> None:
        if self.run.imitate_updates and self.agent.action != "nodes":
            raise ValueError("run.imitate_updates warm-starts the node head; it needs agent.action=nodes")
        if self.ppo.temperature != 1.0 and self.agent.action != "nodes":
            raise ValueError("ppo.temperature tempers the node head's draws; it needs agent.action=nodes")

    def to_dict(self) -> dict:
        run = asdict(self.run)
        run["density"] = self.run.density.value
        return {
            "preset": self.preset, "agent": self.agent.to_dict(), "ppo": asdict(self.ppo), "run": run, "sim": asdict(self.sim),
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    @classmethod
    def from_dict(cls, d: dict) -> "TrainConfig":
        """From :meth:`to_dict`; a PPO or run field missing from a saved config takes the value
        it had before it existed (:data:`BEFORE_PPO`, :data:`BEFORE_RUN`); a config without
        rules, or of a retired agent, raises :class:`~graphsparse_cli.config.RetiredError`."""
        sim = rules_from_dict(d.get("sim"))
        ppo = PPOConfig(**{**BEFORE_PPO, **d["ppo"]})
        return cls(d["preset"], AgentConfig.from_dict(d["agent"]), ppo, RunConfig(**{**BEFORE_RUN, **d["run"]}), sim)


PRESETS: dict[str, TrainConfig] = {
    "paper": TrainConfig("paper"),
    "cpu": TrainConfig(
        "cpu",
        AgentConfig(d_model=64, layers=2, heads=4, head_dim=16, ff_dim=128, mem_len=100, d_comp=8, hidden=(256, 256)),
        PPOConfig(learning_rate=3e-4, update_timesteps=1024, minibatches=8),
        RunConfig(timesteps=300_000, envs=2, eval_every=10, eval_episodes=24),
    ),
    "tiny": TrainConfig(
        "tiny",
        AgentConfig(d_model=16, layers=1, heads=2, head_dim=8, ff_dim=32, mem_len=100, d_comp=2, hidden=(32,), components=4),
        PPOConfig(learning_rate=1e-3, update_timesteps=32, epochs=2, minibatches=4, critic_only_updates=1),
        RunConfig(timesteps=64, moves=10, envs=2, eval_every=1, eval_episodes=2),
    ),
}

SECTIONS = ("agent", "ppo", "run", "sim")


class ConfigError(ValueError):
    pass


def _section(cfg: TrainConfig, name: str):
    return getattr(cfg, name)


def _coerce(current: object, text: object, key: str, optional: bool = False) -> object:
    """A TOML value or a ``--set`` string, converted to the type of the field's current value;
    ``optional`` fields also take ``none`` (e.g. ``ppo.target_kl=none``: no early stop)."""
    if optional and str(text).lower() in ("none", "off"):
        return None
    if isinstance(current, bool):
        if isinstance(text, bool):
            return text
        if str(text).lower() in ("true", "1", "yes"):
            return True
        if str(text).lower() in ("false", "0", "no"):
            return False
        raise ConfigError(f"{key} takes true or false, got {text!r}")
    if isinstance(current, tuple):
        items = text if isinstance(text, list) else [t for t in str(text).strip("[]").split(",") if t.strip()]
        try:
            return tuple(int(t) for t in items)
        except (TypeError, ValueError):
            raise ConfigError(f"{key} takes a comma list of integers, got {text!r}") from None
    if isinstance(current, Density):
        try:
            return Density(str(text))
        except ValueError:
            raise ConfigError(f"{key} takes one of {', '.join(d.value for d in Density)}, got {text!r}") from None
    if current is None or isinstance(current, float):
        try:
            return float(text)
        except (TypeError, ValueError):
            raise ConfigError(f"{key} takes a number, got {text!r}") from None
    if isinstance(current, int):
        try:
            value = float(text)
        except (TypeError, ValueError):
            raise ConfigError(f"{key} takes an integer, got {text!r}") from None
        if value != int(value):
            raise ConfigError(f"{key} takes an integer, got {text!r}")
        return int(value)
    return text


def apply_overrides(cfg: TrainConfig, overrides: dict[str, dict[str, object]]) -> TrainConfig:
    """``{"ppo": {"learning_rate": 3e-4}, ...}`` applied over ``cfg``, validated."""
    for section, values in overrides.items():
        if section not in SECTIONS:
            raise ConfigError(f"unknown config section {section!r}; accepted: {', '.join(SECTIONS)}")
        current = _section(cfg, section)
        if section == "sim":
            try:
                cfg = replace(cfg, sim=current.override(values))
            except ValueError as err:
                raise ConfigError(str(err)) from None
            continue
        fields = {f.name: f for f in dataclasses.fields(current)}
        names = set(fields)
        changes = {}
        for key, value in values.items():
            if key not in names:
                raise ConfigError(f"unknown setting {section}.{key}; accepted: {', '.join(sorted(names))}")
            optional = "None" in str(fields[key].type)
            changes[key] = _coerce(getattr(current, key), value, f"{section}.{key}", optional)
        try:
            cfg = replace(cfg, **{section: replace(current, **changes)})
        except ValueError as err:
            raise ConfigError(str(err)) from None
    return cfg


def parse_set(items: list[str]) -> dict[str, dict[str, object]]:
    """``["ppo.learning_rate=3e-4", ...]`` -> nested overrides."""
    out: dict[str, dict[str, object]] = {}
    for item in items:
        key, sep, value = item.partition("=")
        section, dot, name = key.strip().partition(".")
        if not sep or not dot or not name:
            raise ConfigError(f"--set takes section.field=value (sections: {', '.join(SECTIONS)}), got {item!r}")
        out.setdefault(section, {})[name] = value.strip()
    return out


def load_toml(path: Path) -> dict[str, dict[str, object]]:
    try:
        data = tomllib.loads(path.read_text())
    except OSError as err:
        raise ConfigError(f"cannot read config file {path}: {err.strerror}") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"config file {path} is not valid TOML: {err}") from None
    for section, values in data.items():
        if not isinstance(values, dict):
            raise ConfigError(f"config file {path}: top-level keys must be sections [{'], ['.join(SECTIONS)}], got {section!r}")
    return data


def resolve(
    preset: str, toml_path: Path | None = None, sets: list[str] | None = None, rules: str = "paper"
) -> TrainConfig:
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}; accepted: {', '.join(PRESETS)}")
    if rules not in PROFILES:
        raise ConfigError(f"unknown rules profile {rules!r}; accepted: {', '.join(PROFILES)}")
    cfg = replace(PRESETS[preset], sim=PROFILES[rules])
    if toml_path is not None:
        cfg = apply_overrides(cfg, load_toml(toml_path))
    if sets:
        cfg = apply_overrides(cfg, parse_set(sets))
    return cfg
