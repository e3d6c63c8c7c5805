"""The agent's architecture as a frozen, validated dataclass (docs/rules.md §6, paper Table II)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from graphsparse_cli.config import PATCH_SIZE
from graphsparse_cli.sim.render import STATES, state_channels


def require_positive_fields(obj: object, section: str, names: tuple[str, ...]) -> None:
    """ValueError naming ``section.field`` for the first of ``names`` that is not a positive integer."""
    for name in names:
        if int(getattr(obj, name)) <= 0:
            raise ValueError(f"{section}.{name} must be a positive integer, got {getattr(obj, name)}")


#: The actor parameterisations (the first is the default).
ACTORS = ("authors", "v1")
#: The action heads: the paper's GMM over the map (the default) or a score per node (issue 18,
#: an extension: :mod:`graphsparse_cli.agent.nodes`).
ACTIONS = ("gmm", "nodes")
#: The node head's table (:mod:`graphsparse_cli.prune.node_table`): the features of a node, in
#: the order of the feature axis, and the id of an empty slot. Here, not beside the head, so
#: that the environments (which build the table) do not import torch.
NODE_FEATURES = ("unknown_near", "reparent_blocked", "children", "depth", "age", "robot_distance", "destination_order")
EMPTY_SLOT = -1
#: The node head's imitation teachers (``run.imitate_teacher``): the zero-training rules whose
#: choice :func:`graphsparse_cli.agent.nodes.teacher_keys` hands to the environments.
IMITATION_TEACHERS = ("frontier", "tips", "tipsdest")


@dataclass(frozen=True)
class AgentConfig:
    """Architecture of the pruning agent; the defaults are the paper's (Table II).

    action : the action head: ``gmm`` (the paper's: a Gaussian mixture over the map scores the
        nodes) or ``nodes`` (an extension, issue 18: a small MLP of ``node_hidden`` units scores
        each prunable node from its patch's GTrXL token and its own features; deletions are a
        Plackett-Luce draw inside each patch's share, :mod:`graphsparse_cli.agent.nodes`).
        Checkpoints saved before this field existed are ``gmm``.
    actor : the actor's parameterisation of the GMM (:mod:`graphsparse_cli.agent.gmm`):
        ``authors`` (the default: the authors' later revision, docs/rules.md §6: squashed
        means, log-stds and weights with the policy noise on the squashed values, weights
        zero-initialised, a Linear -> tanh -> Linear -> LayerNorm compression) or ``v1`` (this
        project's first actor: noise on raw values squashed afterwards, a linear compression;
        checkpoints saved before this field existed are ``v1``).
    state : the state image, ``gray`` (one channel at the docs/rules.md §6 levels, the authors' later
        revision: the default) or ``rgb`` (three channels, their first upload; checkpoints saved
        before this field existed are ``rgb``).
    image_size, patch_size : the state is ``channels x image_size x image_size``, cut into
        ``(image_size / patch_size)^2`` tokens (250 / 25 -> 100).
    d_model, layers, heads, head_dim, ff_dim : the GTrXL encoder.
    mem_len : hidden states (tokens) remembered per layer across the timesteps of an episode;
        with 100 tokens per timestep, 100 is exactly the previous timestep.
    d_comp : per-token compression; ``tokens * d_comp`` features feed the heads (100 x 64 = 6400).
    hidden : hidden widths of the actor and critic MLPs (tanh) after the 6400 features.
    components : K, GMM components; weight_threshold : lambda_w.
    sigma_min, sigma_max : range of an active component's std under the ``v1`` actor (map
        units, map = [0, 1]^2); the ``authors`` actor's log-std range is fixed, [-4, -0.5].
    init_log_std : initial state-independent log-std of the policy's Gaussian noise (the
        authors' e^-1 by default; v1 checkpoints carry their -0.5).
    """

    actor: str = "authors"
    action: str = "gmm"
    node_hidden: int = 64
    state: str = "gray"
    image_size: int = 250
    patch_size: int = PATCH_SIZE
    d_model: int = 1024
    layers: int = 3
    heads: int = 8
    head_dim: int = 512
    ff_dim: int = 512
    mem_len: int = 100
    d_comp: int = 64
    hidden: tuple[int, ...] = (1600, 512, 512, 512, 512)
    components: int = 32
    weight_threshold: float = 0.5
    sigma_min: float = 0.01
    sigma_max: float = 0.5
    init_log_std: float = -1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        positive = ("image_size", "patch_size", "d_model", "layers", "heads", "head_dim", "ff_dim", "d_comp", "components")
        require_positive_fields(self, "agent", positive)
        if self.action not in ACTIONS:
            raise ValueError(f"agent.action takes one of {', '.join(ACTIONS)}, got {self.action!r}")
        if self.node_hidden <= 0:
            raise ValueError(f"agent.node_hidden must be a positive integer, got {self.node_hidden}")
        if self.actor not in ACTORS:
            raise ValueError(f"agent.actor takes one of {', '.join(ACTORS)}, got {self.actor!r}")
        if self.state not in STATES:
            raise ValueError(f"agent.state takes one of {', '.join(STATES)}, got {self.state!r}")
        if self.image_size % self.patch_size:
            raise ValueError(f"agent.patch_size {self.patch_size} must divide agent.image_size {self.image_size}")
        if self.mem_len < 0:
            raise ValueError(f"agent.mem_len must be >= 0, got {self.mem_len}")
        if not self.hidden or min(self.hidden) <= 0:
            raise ValueError(f"agent.hidden must be a non-empty list of positive widths, got {list(self.hidden)}")
        if not 0.0 < self.weight_threshold < 1.0:
            raise ValueError(f"agent.weight_threshold must be in (0, 1), got {self.weight_threshold}")
        if not 0.0 < self.sigma_min < self.sigma_max:
            raise ValueError(f"need 0 < agent.sigma_min < agent.sigma_max, got {self.sigma_min}, {self.sigma_max}")

    @property
    def patches_per_side(self) -> int:
        return self.image_size // self.patch_size

    @property
    def tokens(self) -> int:
        return self.patches_per_side**2

    @property
    def channels(self) -> int:
        return state_channels(self.state)

    @property
    def patch_dim(self) -> int:
        return self.channels * self.patch_size**2

    @property
    def features(self) -> int:
        return self.tokens * self.d_comp

    @property
    def action_dim(self) -> int:
        """Per component: mean (2), std (2), mixing weight (1)."""
        return 5 * self.components

    @classmethod
    def from_dict(cls, d: dict) -> "AgentConfig":
        """From :meth:`to_dict`; a dict saved before ``state`` existed is an RGB agent, one saved
        before ``actor`` existed a ``v1`` actor (and before ``init_log_std`` changed, -0.5)."""
        return cls(**{"state": "rgb", "actor": "v1", "init_log_std": -0.5, **d})

    def to_dict(self) -> dict:
        d = asdict(self)
        d["hidden"] = list(self.hidden)
        return d
