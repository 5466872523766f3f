"""Contact requests: reachable requests from collision-free starts whose exact joint change penetrates.

These are where the self-collision loss L_self has a gradient and disagrees with L_point; the training evaluates L_self
on them (`crossgrasp.adaptation.train`), and the benchmark measures how often an adapter still penetrates on them.
`find_contact_starts` searches them once (1.3-1.9 % of uniform candidates on the shipped hands); `contact_requests`
draws from such a bank with jitter.

Example:
    >>> from crossgrasp.adaptation.requests import FingerKeyPoints
    >>> from crossgrasp.hands import HandKinematics, load_hand
    >>> kin = HandKinematics(load_hand("allegro"), num_surface_points=500)
    >>> starts, steps, tried = find_contact_starts(kin, 2, torch.Generator().manual_seed(0))
    >>> req = contact_requests(kin, FingerKeyPoints(kin), starts, steps, 4, torch.Generator().manual_seed(1))
    >>> tuple(req.qpos.shape) == (4, kin.spec.dof)
    True
"""

from __future__ import annotations

import torch
from tqdm.auto import tqdm

from crossgrasp.adaptation.requests import FingerKeyPoints, Requests
from crossgrasp.hands.kinematics import HandKinematics
from crossgrasp.layout import ACTION_LAYOUT

__all__ = ["COLLISION_THRESHOLD", "contact_requests", "find_contact_starts"]

COLLISION_THRESHOLD = 1e-4  # m of summed penetration depth: above it a configuration counts as self-colliding


@torch.no_grad()
def find_contact_starts(
    kin: HandKinematics,
    count: int,
    generator: torch.Generator,
    *,
    max_joint: float = ACTION_LAYOUT.max_joint,
    chunk: int = 512,
    max_candidates: int = 200_000,
    threshold: float = COLLISION_THRESHOLD,
    progress: bool = False,
) -> tuple[torch.Tensor, torch.Tensor, int]:
    """Search (j, dj_true) with a collision-free start, L_self(j) <= threshold, whose exact joint change penetrates,
    L_self(j + dj_true) > threshold (j uniform in the limits, dj_true ~ U[-m, m]^C clipped to the limits).

    These are the requests where L_self has a gradient and disagrees with L_point: 1.3-1.9 % of uniform candidates on
    the shipped hands, so a search costs about 40-90 ms per case on one core (two no-grad L_self evaluations per free
    candidate).

    Returns:
        (N, C) starts, (N, C) joint changes (N = count unless `max_candidates` ran out first), and the candidates tried.
    """
    starts, steps, tried = [], [], 0
    bar = tqdm(total=count, desc=f"contact search {kin.spec.name}", disable=not progress)
    found = 0
    while found < count and tried < max_candidates:
        q = kin.random_pose(chunk, generator)
        dq = (2 * torch.rand(q.shape, generator=generator, dtype=q.dtype) - 1) * max_joint
        tried += chunk
        free = kin.self_collision(q) <= threshold
        q, dq = q[free], dq[free]
        target = torch.minimum(torch.maximum(q + dq, kin.lower), kin.upper)
        hit = kin.self_collision(target) > threshold
        starts.append(q[hit])
        steps.append((target - q)[hit])
        found += int(hit.sum())
        bar.update(min(int(hit.sum()), count - bar.n))
    bar.close()
    return torch.cat(starts)[:count], torch.cat(steps)[:count], tried


@torch.no_grad()
def contact_requests(
    kin: HandKinematics,
    fk: FingerKeyPoints,
    starts: torch.Tensor,
    steps: torch.Tensor,
    batch: int,
    generator: torch.Generator,
    *,
    max_joint: float = ACTION_LAYOUT.max_joint,
    jitter: float = 0.25,
    stretch: tuple[float, float] = (0.75, 1.25),
    index: torch.Tensor | None = None,
) -> Requests:
    """Draw `batch` reachable requests from a contact bank (`find_contact_starts`), augmented: the start moved by up to
    `jitter` x m per joint, the joint change scaled by U[stretch] (both clipped to the box and the limits). `index`
    (batch,) picks the cases instead of a uniform draw (with `jitter=0, stretch=(1, 1)`: the bank itself, in order)."""
    i = torch.randint(len(starts), (batch,), generator=generator) if index is None else index
    C, dtype = starts.shape[1], starts.dtype
    q = starts[i] + jitter * max_joint * (2 * torch.rand(batch, C, generator=generator, dtype=dtype) - 1)
    q = torch.minimum(torch.maximum(q, kin.lower), kin.upper)
    lo, hi = stretch
    alpha = lo + (hi - lo) * torch.rand(batch, 1, generator=generator, dtype=dtype)
    target = torch.minimum(torch.maximum(q + (alpha * steps[i]).clamp(-max_joint, max_joint), kin.lower), kin.upper)
    p = fk(torch.cat([q, target]))
    K = kin.spec.num_fingers
    key_points = torch.cat([torch.zeros(batch, 1, 3, dtype=dtype), p[:batch]], dim=1)
    disp = (p[batch:] - p[:batch]).reshape(batch, K, 2, 3)
    return Requests(q, key_points, disp, torch.ones(batch, dtype=torch.bool), target - q)
