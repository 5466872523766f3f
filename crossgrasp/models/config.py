"""`ModelConfig`: every size of the policy and critic networks, and the bounds of the action they act in.

Example:
    >>> cfg = ModelConfig(d_model=32, point_widths=[16, 32], ff_dim=64)
    >>> cfg.point_widths, cfg.layout.policy_dim(5)
    ((16, 32), 37)
"""

from __future__ import annotations

from dataclasses import dataclass

from crossgrasp.layout import ACTION_LAYOUT, ActionLayout

__all__ = ["VARIANTS", "ModelConfig"]

VARIANTS = ("transformer", "concat", "single")


@dataclass(frozen=True)
class ModelConfig:
    """Every size of the policy and critic networks.

    The defaults are the CPU sizes chosen with `benchmarks/bench_models.py` (results in
    `benchmarks/results/models.json`): the policy's forward at batch 1, n = 4096, one thread stays under 3 ms, and a
    SAC update at batch 32, n = 512 costs ~0.15 s on one core. The paper's widths ("paper-like" there) cost ~10x more.

    Attributes:
        variant: "transformer" (the paper's), "concat" (UNI+IBS: token embeddings concatenated, an MLP instead of the
            transformer) or "single" (a joint-space policy for one hand: qpos + a global PointNet).
        d_model: token width.
        num_layers: transformer encoder layers N.
        num_heads: attention heads (must divide d_model).
        ff_dim: the transformer's feed-forward width.
        point_widths: the shared per-point MLP of the local PointNets (one ReLU layer per width).
        global_widths: a separate per-point MLP for the global PointNet; None shares `point_widths` (then the global
            token pools the shared features over all points).
        key_hidden: hidden width of the per-finger key point MLP (9-D in: 2 key points + r).
        head_hidden: hidden width of the output heads (per-finger head, the two max-pooling branches, the critic's).
        concat_hidden: hidden widths of the "concat" variant's MLP.
        single_hidden: hidden widths of the "single" variant's MLP.
        max_fingers: the largest K the embeddings cover (the "concat" variant pads to it).
        unit_vectors: the IBS carries the 6 unit-vector columns (F = K + 14 instead of K + 8).
        length_scale: lengths in the inputs (m) are divided by it.
        rotation_scale: rotation vectors (rad) are divided by it.
        init_scale: the policy's pre-tanh standard deviation for a zero network output.
        min_scale: the smallest pre-tanh standard deviation.
        max_keypoint: the bound on each key point displacement coordinate (m) (AdapterTransform's).
        max_translation: the bound on each dp coordinate (m).
        max_rotation: the bound on each dr coordinate (rad).
        max_joint: the bound on each joint change of the "single" variant (rad) (GraspEnv's).
        The four bounds default to `crossgrasp.layout.ACTION_LAYOUT`'s; `layout` is the `ActionLayout` they make.
    """

    variant: str = "transformer"
    d_model: int = 64
    num_layers: int = 2
    num_heads: int = 4
    ff_dim: int = 128
    point_widths: tuple[int, ...] = (32, 64)
    global_widths: tuple[int, ...] | None = None
    key_hidden: int = 64
    head_hidden: int = 64
    concat_hidden: tuple[int, ...] = (512, 256)
    single_hidden: tuple[int, ...] = (256, 256)
    max_fingers: int = 5
    unit_vectors: bool = False
    length_scale: float = 0.1
    rotation_scale: float = 1.0
    init_scale: float = 1.0
    min_scale: float = 1e-4
    max_keypoint: float = ACTION_LAYOUT.max_keypoint
    max_translation: float = ACTION_LAYOUT.max_translation
    max_rotation: float = ACTION_LAYOUT.max_rotation
    max_joint: float = ACTION_LAYOUT.max_joint

    def __post_init__(self) -> None:
        if self.variant not in VARIANTS:
            raise ValueError(f"ModelConfig.variant must be one of {VARIANTS}, got {self.variant!r}")
        for name in ("d_model", "num_heads", "ff_dim", "key_hidden", "head_hidden", "max_fingers"):
            if getattr(self, name) < 1:
                raise ValueError(f"ModelConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.num_layers < 0:
            raise ValueError(f"ModelConfig.num_layers must be >= 0, got {self.num_layers}")
        if self.d_model % self.num_heads:
            raise ValueError(f"ModelConfig.num_heads ({self.num_heads}) must divide d_model ({self.d_model})")
        if not self.point_widths:
            raise ValueError("ModelConfig.point_widths needs at least one width")
        for name in ("length_scale", "rotation_scale", "init_scale", "min_scale", "max_keypoint", "max_translation",
                     "max_rotation", "max_joint"):  # fmt: skip
            if not getattr(self, name) > 0:
                raise ValueError(f"ModelConfig.{name} must be > 0, got {getattr(self, name)}")
        # tuples even when built from YAML lists
        object.__setattr__(self, "point_widths", tuple(self.point_widths))
        if self.global_widths is not None:
            object.__setattr__(self, "global_widths", tuple(self.global_widths))
        object.__setattr__(self, "concat_hidden", tuple(self.concat_hidden))
        object.__setattr__(self, "single_hidden", tuple(self.single_hidden))

    @property
    def layout(self) -> ActionLayout:
        """The `ActionLayout` with this config's bounds (the actor's and critic's action order and bounds)."""
        return ActionLayout.from_config(self)
