"""The agent's architecture as a frozen, validated dataclass (docs/rules.md §6, paper Table II)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from graphsparse_cli.config import PATCH_SIZE, retired


def require_positive_fields(obj: object, section: str, names: tuple[str, ...]) -> None:
    """ValueError naming ``section.field`` for the first of ``names`` that is not a positive integer."""
    for name in names:
        if int(getattr(obj, name)) <= 0:
            raise ValueError(f"{section}.{name} must be a positive integer, got {getattr(obj, name)}")


#: The state image the agent reads: the grayscale frame (:mod:`graphsparse_cli.explore.render`).
STATE = "gray"
#: The action heads (:mod:`graphsparse_cli.agent.heads`): the paper's GMM over the map (the
#: default) or a score per node (an extension).
ACTIONS = ("gmm", "nodes")


@dataclass(frozen=True)
class AgentConfig:
    """Architecture of the pruning agent; the defaults are the paper's (Table II).

    action : the action head (:mod:`graphsparse_cli.agent.heads`): ``gmm`` (the paper's: a
        Gaussian mixture over the map scores the nodes, in the authors' later parameterisation,
        docs/rules.md §6: squashed means, log-stds and weights with the policy noise on the
        squashed values) or ``nodes`` (an extension: a small MLP of ``node_hidden`` units scores
        each prunable node from its patch's GTrXL token and its own features; deletions are a
        Plackett-Luce draw inside each patch's share). Checkpoints saved before this field
        existed are ``gmm``.
    image_size, patch_size : the state is ``channels x image_size x image_size``, cut into
        ``(image_size / patch_size)^2`` tokens (250 / 25 -> 100).
    d_model, layers, heads, head_dim, ff_dim : the GTrXL encoder.
    mem_len : hidden states (tokens) remembered per layer across the timesteps of an episode;
        with 100 tokens per timestep, 100 is exactly the previous timestep.
    d_comp : per-token compression; ``tokens * d_comp`` features feed the heads (100 x 64 = 6400).
    hidden : hidden widths of the actor and critic MLPs (tanh) after the 6400 features.
    components : K, GMM components; weight_threshold : lambda_w.
    init_log_std : initial state-independent log-std of the policy's Gaussian noise (the
        authors' e^-1 by default).

    The state image is the one-channel grayscale frame of docs/rules.md §6, cut into
    ``(image_size / patch_size)^2`` patches.
    """

    action: str = "gmm"
    node_hidden: int = 64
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
    init_log_std: float = -1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        positive = ("image_size", "patch_size", "d_model", "layers", "heads", "head_dim", "ff_dim", "d_comp", "components")
        require_positive_fields(self, "agent", positive)
        if self.action not in ACTIONS:
            raise ValueError(f"agent.action takes one of {', '.join(ACTIONS)}, got {self.action!r}")
        if self.node_hidden <= 0:
            raise ValueError(f"agent.node_hidden must be a positive integer, got {self.node_hidden}")
        if self.image_size % self.patch_size:
            raise ValueError(f"agent.patch_size {self.patch_size} must divide agent.image_size {self.image_size}")
        if self.mem_len < 0:
            raise ValueError(f"agent.mem_len must be >= 0, got {self.mem_len}")
        if not self.hidden or min(self.hidden) <= 0:
            raise ValueError(f"agent.hidden must be a non-empty list of positive widths, got {list(self.hidden)}")
        if not 0.0 < self.weight_threshold < 1.0:
            raise ValueError(f"agent.weight_threshold must be in (0, 1), got {self.weight_threshold}")

    @property
    def patches_per_side(self) -> int:
        return self.image_size // self.patch_size

    @property
    def tokens(self) -> int:
        return self.patches_per_side**2

    @property
    def channels(self) -> int:
        """Channels of the state image: one (grayscale)."""
        return 1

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
        """From :meth:`to_dict`. Dicts of the releases that recorded ``actor`` and ``state`` read
        as long as they name the variants built here (``authors``, ``gray``); a dict of the v1
        actor or the RGB state (or saved before those fields existed, which means both) raises
        :class:`~graphsparse_cli.config.RetiredError`."""
        d = dict(d)
        actor, state = d.pop("actor", "v1"), d.pop("state", "rgb")
        d.pop("sigma_min", None), d.pop("sigma_max", None)  # the v1 actor's std range
        variants = [name for name, bad in (("the v1 actor", actor != "authors"), ("the RGB state", state != STATE)) if bad]
        if variants:
            raise retired(" and ".join(variants))
        return cls(**d)

    def to_dict(self) -> dict:
        """The fields, and the variant they build (``actor``, ``state``: what tells a dict of
        this release from one of the retired variants, :meth:`from_dict`)."""
        d = asdict(self)
        d["hidden"] = list(self.hidden)
        return {**d, "actor": "authors", "state": STATE}
