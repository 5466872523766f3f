"""`LearnedAdapter`: the paper's hand-specific MLP from key point displacements to joint changes (section 4).

Input (per sample): the actuated joint angles j (C), the current key points without the rotation r, i.e. p_0 and every
finger's (middle, tip) in the hand frame, flattened (3 (2K+1)), and the requested displacements (6K). Output: the joint
change dj (C), bounded to the per-step joint bound and to the joint limits (see `LearnedAdapter`). It has the same
`forward(qpos, key_points, displacement)` interface as `crossgrasp.hands.jacobian.JacobianAdapter`, so it plugs into
`crossgrasp.transforms.AdapterTransform` unchanged. Training: `crossgrasp.adaptation.train.train_adapter`.

No PyBullet and no TorchRL here.
"""

from __future__ import annotations

import itertools
import logging
import math
from collections.abc import Sequence
from typing import ClassVar

import torch
import torch.nn.functional as F
from torch import nn

from crossgrasp.adaptation.inference import infer_folded
from crossgrasp.hands.jacobian import check_adapter_inputs
from crossgrasp.hands.spec import HandSpec
from crossgrasp.layout import ACTION_LAYOUT

logger = logging.getLogger(__name__)

__all__ = ["LearnedAdapter", "check_adapter_inputs"]


class LearnedAdapter(nn.Module):
    """MLP adapter: (joint angles, key points, requested key point displacements) -> bounded joint change.

    Input: x = [j (C), key points (3 (2K+1)), displacements (6K)], normalised (when `normalize`) as x * `in_gain` +
    `in_offset`: joint angles mapped to [-1, 1] by the limits, key points to (p - mean) / std per coordinate
    (`set_key_point_stats`; `train_adapter` sets them from the hand's key points at random poses, and they are saved
    with the weights), displacements divided by `max_keypoint` (the policy's per-step bound, 5 mm).

    Structure. ``"dense"``: one MLP on the whole x, as the paper describes. ``"finger"`` (default): one MLP per
    finger, batched into a single block-diagonal network (one `baddbmm` per layer). Finger k's MLP outputs the changes
    of its own joints and of the joints on no finger (palm joints such as Schunk's spread; their outputs are summed
    over fingers). Its input (``context``): ``"all"`` (default) the whole x with the finger's own request first, so
    that what another finger does (which matters for collisions between fingers) is visible; ``"own"`` only its
    joints, the palm joints, its two key points and its two requested displacements (a finger's key points depend on
    nothing else, so that suffices for tracking, and tracks slightly better: 0.047 against 0.064 median residual on
    Shadow after 3k updates, but cannot represent collisions between fingers).

    Head. ``"mlp"``: the last layer gives the raw joint output r. ``"bilinear"`` (default): the last layer gives an
    input-dependent matrix A(x) and r = A(x) [d; 1], d the finger's normalised requested displacements: the IK map is
    locally linear in the request (dq ~ J^+ dp), which this head represents directly instead of through products of
    hidden units.

    Output bound: with lo = clamp(lower - j, -m, m), hi = clamp(upper - j, -m, m) (m = `max_joint`): ``"clamp"``
    (default) dq = clamp(m r, lo, hi), linear inside the box, so the bilinear head stays linear in the request;
    ``"sigmoid"`` dq = lo + (hi - lo) sigmoid(r), i.e. m tanh(r / 2) away from the limits (smooth, but it bends the
    linear map near the bound where reachable requests often are). Either way j + dq never leaves the limits (up to
    rounding) and a pose outside them is pulled back by at most m per step.

    Measured (Shadow, 3k updates each, held-out reachable requests from collision-free starts, median residual
    |FK(j + dq) - FK(j) - dp| / |dp|; details in `checkpoints/adapters/README.md`): the paper-literal dense MLP (256 x 3,
    tanh bound) 0.24; + bilinear head 0.20; finger structure 0.14; clamp bound 0.11; policy-like requests weighted 0.1
    in training 0.075; ReLU instead of ELU 0.047 (and faster).

    Without autograd the forward pass runs a folded copy of the weights (normalisation in the first layer, scatter,
    displacement gains and m in the last) in a handful of batched ops, because at batch 1 the cost is per-op
    dispatch, not arithmetic (`benchmarks/bench_adaptation.py` times it); with autograd the plain parametrisation.

    Args:
        spec: the hand (its name, C = `spec.dof`, K = `spec.num_fingers`, fingers' joints and joint limits are used).
        hidden: hidden layer widths (per finger MLP in the finger structure).
        max_joint: m, the per-step bound on each joint change (rad): 0.025, the env's.
        max_keypoint: the displacement scale (m) the input is divided by: 0.005, the policy's per-step bound.
        normalize: normalise inputs as above; False feeds the raw values (the output is bounded either way).
        activation: "elu" (default), "relu", "silu" or "tanh".
        structure: "finger" or "dense" (see above).
        head: "bilinear" or "mlp" (see above).
        bound: "clamp" or "sigmoid" (see above).
        context: "all" or "own", what a finger's MLP sees in the finger structure (see above).

    Attributes:
        hand_name, dof, num_fingers: what a checkpoint is validated against.

    Shapes: qpos (B, C); key_points (B, 2K+1, 3), the current key points in the hand frame with p_0 first (as
    `HandKinematics.key_points` gives them); displacement (B, K, 2, 3), the requested per-finger (middle, tip)
    displacements in the hand frame, metres; -> dq (B, C). Unbatched inputs are treated as B = 1.

    Example:
        >>> import torch
        >>> from crossgrasp.hands import HandKinematics, load_hand
        >>> spec = load_hand("allegro")
        >>> adapter = LearnedAdapter(spec)
        >>> kin = HandKinematics(spec, num_surface_points=500)
        >>> q = kin.rest_pose().unsqueeze(0)
        >>> dq = adapter(q, kin.key_points(q), torch.full((1, 4, 2, 3), 0.002))
        >>> dq.shape, bool(dq.abs().max() <= 0.025)
        (torch.Size([1, 16]), True)
    """

    STRUCTURES = ("finger", "dense")
    HEADS = ("bilinear", "mlp")
    BOUNDS = ("clamp", "sigmoid")
    CONTEXTS = ("all", "own")
    ACTIVATIONS: ClassVar[dict] = {"elu": F.elu, "relu": F.relu, "silu": F.silu, "tanh": torch.tanh}

    def __init__(
        self,
        spec: HandSpec,
        *,
        hidden: Sequence[int] = (96, 96),
        max_joint: float = ACTION_LAYOUT.max_joint,
        max_keypoint: float = ACTION_LAYOUT.max_keypoint,
        normalize: bool = True,
        activation: str = "relu",
        structure: str = "finger",
        head: str = "bilinear",
        bound: str = "clamp",
        context: str = "all",
    ) -> None:
        super().__init__()
        hidden = tuple(int(h) for h in hidden)
        if not hidden or min(hidden) < 1:
            raise ValueError(f"hidden must be a non-empty sequence of positive widths, got {hidden}")
        if not max_joint > 0:
            raise ValueError(f"max_joint must be > 0 (radians), got {max_joint}")
        if not max_keypoint > 0:
            raise ValueError(f"max_keypoint must be > 0 (metres), got {max_keypoint}")
        for name, value, valid in (
            ("activation", activation, tuple(self.ACTIVATIONS)),
            ("structure", structure, self.STRUCTURES),
            ("head", head, self.HEADS),
            ("bound", bound, self.BOUNDS),
            ("context", context, self.CONTEXTS),
        ):
            if value not in valid:
                raise ValueError(f"{name} must be one of {valid}, got {value!r}")
        self.hand_name: str = spec.name
        self.dof: int = spec.dof
        self.num_fingers: int = spec.num_fingers
        self.hidden = hidden
        self.max_joint = float(max_joint)
        self.max_keypoint = float(max_keypoint)
        self.normalize = bool(normalize)
        self.activation = activation
        self.structure = structure
        self.head = head
        self.bound = bound
        self.context = context
        self._act = self.ACTIVATIONS[activation]
        C, K, D = self.dof, self.num_fingers, self.input_dim
        lower = torch.tensor(spec.lower, dtype=torch.float32)
        upper = torch.tensor(spec.upper, dtype=torch.float32)
        if not bool((upper > lower).all()):
            bad = [spec.joint_names[i] for i in torch.nonzero(upper <= lower).flatten().tolist()]
            raise ValueError(f"every joint needs upper > lower to be normalised; not so for {bad}")
        self.register_buffer("limits", torch.stack([lower, upper]))  # (2, C)
        # x is extended by two constant columns, PAD (always 0) and ONE (always 1): xn = x_ext * gain + offset
        PAD, ONE = D, D + 1
        gain, offset = torch.ones(D + 2), torch.zeros(D + 2)
        gain[PAD:], offset[ONE] = 0.0, 1.0
        kp0, d0 = C, C + 3 * (2 * K + 1)  # where key points and displacements start in x
        if self.normalize:
            gain[:C] = 2 / (upper - lower)
            offset[:C] = -2 * lower / (upper - lower) - 1
            gain[kp0:d0] = 10.0  # key points / 0.1 m until `set_key_point_stats`
            gain[d0:D] = 1 / self.max_keypoint
        self.register_buffer("in_gain", gain)
        self.register_buffer("in_offset", offset)

        # groups: (input features, output joints); every group's input starts with its n_d displacements and ONE, so
        # the bilinear head's [d, 1] is a slice of the gathered input
        if structure == "dense":
            groups = [([*range(d0, D), ONE, *range(d0)], list(range(C)))]
            n_d = 6 * K
        else:
            index = {n: i for i, n in enumerate(spec.joint_names)}
            on_finger = {n for f in spec.fingers for n in f.joints}
            palm = [i for i, n in enumerate(spec.joint_names) if n not in on_finger]
            groups = []
            for k, f in enumerate(spec.fingers):
                joints = sorted(index[n] for n in f.joints if n in index) + palm
                kp = list(range(kp0 + 3 * (1 + 2 * k), kp0 + 3 * (3 + 2 * k)))
                dp = list(range(d0 + 6 * k, d0 + 6 * k + 6))
                if context == "all":  # the whole input, own request first: other fingers' state and requests too
                    rest = [i for i in range(D) if i not in dp]
                    groups.append(([*dp, ONE, *rest], joints))
                else:
                    groups.append(([*dp, ONE, *kp, *joints], joints))
            n_d = 6
        G = len(groups)
        n_in, n_out = max(len(g[0]) for g in groups), max(len(g[1]) for g in groups)
        in_index = torch.tensor([g[0] + [PAD] * (n_in - len(g[0])) for g in groups])  # (G, n_in)
        out_index = torch.tensor([g[1] + [C] * (n_out - len(g[1])) for g in groups])  # (G, n_out); C is dropped
        self.register_buffer("in_index", in_index)
        self.register_buffer("out_index", out_index.flatten())
        self._identity_out = G == 1 and n_out == C and bool((out_index[0] == torch.arange(C)).all())
        width_out = n_out * (n_d + 1) if head == "bilinear" else n_out
        # layer l: W (G, in, out), b (G, 1, out), applied as h <- act(b + h W) on h (G, B, features)
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        widths = [n_in, *hidden, width_out]
        for i, (w_in, w_out) in enumerate(itertools.pairwise(widths)):
            fan_in = max(len(g[0]) - 1 for g in groups) if i == 0 else w_in  # ONE plays the bias
            bound = 1 / math.sqrt(fan_in)  # nn.Linear's default initialisation, per group
            scale = 0.1 if i == len(widths) - 2 else 1.0  # the last layer starts small: dq near 0
            self.weights.append(nn.Parameter(torch.empty(G, w_in, w_out).uniform_(-bound, bound) * scale))
            self.biases.append(nn.Parameter(torch.empty(G, 1, w_out).uniform_(-bound, bound) * scale))
        with torch.no_grad():
            self.weights[0][in_index == PAD] = 0.0  # padded inputs (always 0) carry no weight
            self.biases[-1].zero_()
        self._n_out, self._n_d = n_out, n_d
        self.register_buffer("_const", torch.tensor([[0.0, 1.0]]), persistent=False)  # the raw PAD and ONE columns

    @property
    def input_dim(self) -> int:
        """C + 3 (2K+1) + 6K."""
        return self.dof + 3 * (2 * self.num_fingers + 1) + 6 * self.num_fingers

    @property
    def lower(self) -> torch.Tensor:
        """(C,) lower joint limits."""
        return self.limits[0]

    @property
    def upper(self) -> torch.Tensor:
        """(C,) upper joint limits."""
        return self.limits[1]

    def config(self) -> dict:
        """The constructor arguments (JSON-able) that rebuild this architecture, plus the hand it is for."""
        return {
            "hand_name": self.hand_name,
            "dof": self.dof,
            "num_fingers": self.num_fingers,
            "hidden": list(self.hidden),
            "max_joint": self.max_joint,
            "max_keypoint": self.max_keypoint,
            "normalize": self.normalize,
            "activation": self.activation,
            "structure": self.structure,
            "head": self.head,
            "bound": self.bound,
            "context": self.context,
        }

    @torch.no_grad()
    def set_key_point_stats(self, key_points: torch.Tensor) -> None:
        """Normalise key points by samples (N, 2K+1, 3): per coordinate mean and std, the std floored at 1 cm (p_0 is
        always 0: its coordinates get mean 0 and scale 1 cm). No effect when `normalize` is False."""
        K = self.num_fingers
        if key_points.dim() != 3 or tuple(key_points.shape[1:]) != (2 * K + 1, 3) or key_points.shape[0] < 2:
            raise ValueError(
                f"key_points must be (N >= 2, {2 * K + 1}, 3) for {self.hand_name!r}, got {tuple(key_points.shape)}"
            )
        if not self.normalize:
            return
        flat = key_points.reshape(key_points.shape[0], -1).to(self.in_gain)
        mean, std = flat.mean(0), flat.std(0).clamp_min(0.01)
        sl = slice(self.dof, self.dof + 3 * (2 * K + 1))
        self.in_gain[sl] = 1 / std
        self.in_offset[sl] = -mean / std

    def _apply(self, fn, recurse=True):  # .to() / .double() replace buffers: drop the cached tensor references
        self.__dict__.pop("_plan", None)
        self.__dict__.pop("_fast", None)
        return super()._apply(fn, recurse)

    def _tensors(self) -> tuple:
        """Every tensor forward needs, in a plain tuple: at batch 1 the attribute lookups through
        `nn.Module.__getattr__` cost as much as the arithmetic. Parameters keep their identity under `load_state_dict`
        and `.to()`; buffers are replaced by `.to()`, which clears this cache (`_apply`)."""
        plan = self.__dict__.get("_plan")
        if plan is None:
            layers = list(zip(self.weights, self.biases, strict=True))
            plan = (self.in_offset, self.in_gain, self.limits, self.in_index, self.out_index, layers)
            self.__dict__["_plan"] = plan
        return plan

    def _inference_plan(self) -> tuple:
        """Without autograd, the same network with the normalisation folded into the first layer and the bilinear
        head's displacement gains, the scatter onto the C joints and (for the clamp bound) m folded into the last one:
        fewer ops per call. Cached until a parameter or the normalisation changes (their in-place version counters)."""
        cached = self.__dict__.get("_fast")
        if cached is not None and [t._version for t in cached[0]] == cached[1]:
            return cached[2]
        offset, gain, _, in_index, out_index, layers = self._tensors()
        with torch.no_grad():
            (W1, b1), last = layers[0], layers[-1]
            g_in, o_in = gain[in_index], offset[in_index]  # (G, n_in): normalised = raw * g + o
            first = (W1 * g_in.unsqueeze(-1), b1 + o_in.unsqueeze(1) @ W1)
            G, C = in_index.shape[0], self.dof
            bilinear = self.head == "bilinear"
            n_out, n_d1 = self._n_out, (self._n_d + 1 if bilinear else 1)
            W, b = last[0].view(G, -1, n_out, n_d1), last[1].view(G, 1, n_out, n_d1)
            if bilinear:  # the raw [d; 1] is gathered instead of the normalised one: fold the gains into A
                scale = torch.cat([g_in[:, : self._n_d], torch.ones(G, 1, dtype=g_in.dtype)], dim=1)  # (G, n_d1)
                W, b = W * scale[:, None, None], b * scale[:, None, None]
            if self.bound == "clamp":
                W, b = W * self.max_joint, b * self.max_joint
            WE = W.new_zeros(G, W.shape[1], C + 1, n_d1)
            bE = b.new_zeros(G, 1, C + 1, n_d1)
            cols = out_index.view(G, n_out)
            for g in range(G):  # palm joints appear in several groups: accumulate
                WE[g].index_add_(1, cols[g], W[g])
                bE[g].index_add_(1, cols[g], b[g])
            WE = WE[:, :, :C].reshape(G, W.shape[1], C * n_d1).contiguous()
            bE = bE[:, :, :C].reshape(G, 1, C * n_d1).contiguous()
            layers_fast = [first, *(tuple(layer) for layer in layers[1:-1])]
            plan = (layers_fast, (bE, WE), n_d1, self.limits.unsqueeze(1), in_index, self._const, gain.dtype)
        watch = [offset, gain, *(t for layer in layers for t in layer)]
        self.__dict__["_fast"] = (watch, [t._version for t in watch], plan)
        return plan

    def _infer(self, qpos: torch.Tensor, key_points: torch.Tensor, displacement: torch.Tensor) -> torch.Tensor:
        """forward without autograd, on the folded weights of `_inference_plan`; inputs already shape-checked."""
        layers, (bE, WE), n_d1, limits, in_index, const, dtype = self._inference_plan()
        B, C, m, act = qpos.shape[0], self.dof, self.max_joint, self._act
        q = qpos if qpos.dtype == dtype else qpos.to(dtype)
        kp = key_points.reshape(B, -1)
        d = displacement.reshape(B, -1)
        if kp.dtype != dtype or d.dtype != dtype:
            kp, d = kp.to(dtype), d.to(dtype)
        x = torch.cat([q, kp, d, const if B == 1 else const.expand(B, 2)], dim=1)  # raw input, PAD = 0, ONE = 1
        if not math.isfinite(float(x.sum())):  # NaN or inf anywhere makes the sum non-finite; one reduction
            check_adapter_inputs(qpos, key_points, displacement, C, self.num_fingers)  # names the culprit
        relu, clamp = self.activation == "relu", self.bound == "clamp"
        if self.activation in ("relu", "elu"):
            dq = infer_folded(x, q, in_index, layers, bE, WE, limits, n_d1, m, relu, clamp)
        else:
            h0 = x[:, in_index].transpose(0, 1)
            h = h0
            for W, b in layers:
                h = act(torch.baddbmm(b, h, W))
            y = torch.baddbmm(bE, h, WE)
            r = (y.view(y.shape[0], B, C, n_d1) * h0[:, :, None, :n_d1]).sum((0, 3)) if n_d1 > 1 else y.sum(0)
            lo, hi = (limits - q).clamp(-m, m).unbind(0)
            dq = torch.clamp(r, lo, hi) if clamp else torch.lerp(lo, hi, torch.sigmoid(r))
        return dq if dq.dtype == qpos.dtype else dq.to(qpos.dtype)

    def forward(self, qpos: torch.Tensor, key_points: torch.Tensor, displacement: torch.Tensor) -> torch.Tensor:
        """(B, C) joints, (B, 2K+1, 3) key points, (B, K, 2, 3) displacements -> (B, C) joint change."""
        C, K = self.dof, self.num_fingers
        B = qpos.shape[0] if qpos.dim() == 2 else -1
        if (  # fast path for well-formed batched input; anything else goes through the full check (and its errors)
            B < 0 or qpos.shape[1] != C or key_points.shape != (B, 2 * K + 1, 3) or displacement.shape != (B, K, 2, 3)
        ):
            qpos, key_points, displacement = check_adapter_inputs(qpos, key_points, displacement, C, K, finite=False)
            B = qpos.shape[0]
        if not torch.is_grad_enabled():
            return self._infer(qpos, key_points, displacement)
        offset, gain, limits, in_index, out_index, layers = self._tensors()
        dtype = gain.dtype
        q = qpos if qpos.dtype == dtype else qpos.to(dtype)
        x = torch.cat(
            [q, key_points.reshape(B, -1).to(dtype), displacement.reshape(B, -1).to(dtype), self._const.expand(B, 2)],
            dim=1,
        )  # (B, D + 2): the raw input, then PAD = 0 and ONE = 1
        if not math.isfinite(float(x.detach().sum())):  # NaN or inf anywhere makes the sum non-finite; one reduction
            check_adapter_inputs(qpos, key_points, displacement, C, K)  # names the culprit
        xn = torch.addcmul(offset, x, gain)  # normalised (PAD stays 0, ONE 1)
        h0 = xn[:, in_index].transpose(0, 1)  # (G, B, n_in): each layer is one baddbmm over the groups
        h, act = h0, self._act
        for W, b in layers[:-1]:
            h = act(torch.baddbmm(b, h, W))
        y = torch.baddbmm(layers[-1][1], h, layers[-1][0])  # (G, B, width_out)
        if self.head == "bilinear":  # r = A(x) [d; 1] per group, [d; 1] the first n_d + 1 inputs
            n_out, n_d1 = self._n_out, self._n_d + 1
            y = (y.view(y.shape[0], B, n_out, n_d1) * h0[:, :, None, :n_d1]).sum(-1)  # (G, B, n_out)
        if self._identity_out:
            r = y[0]
        else:
            flat = y.transpose(0, 1).reshape(B, -1)
            r = flat.new_zeros(B, C + 1).index_add_(1, out_index, flat)[:, :C]  # palm joints: summed over groups
        m = self.max_joint
        lo_hi = (limits.unsqueeze(1) - q).clamp(-m, m)  # (2, B, C)
        if self.bound == "clamp":
            dq = torch.clamp(r * m, lo_hi[0], lo_hi[1])
        else:
            dq = torch.lerp(lo_hi[0], lo_hi[1], torch.sigmoid(r))
        return dq if dq.dtype == qpos.dtype else dq.to(qpos.dtype)

    def extra_repr(self) -> str:
        return (
            f"hand={self.hand_name}, C={self.dof}, K={self.num_fingers}, structure={self.structure}, "
            f"head={self.head}, hidden={self.hidden}, max_joint={self.max_joint}, activation={self.activation}"
        )
