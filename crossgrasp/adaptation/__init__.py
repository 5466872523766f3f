"""Hand-specific adapters from key point displacements to joint changes (paper section 4, Table 2).

- `LearnedAdapter`: the paper's MLP (LB-IK+SC once trained with the self-collision loss), trained by `train_adapter`.
- `OptimisationIK`: per-call optimisation of the joint change (OB-IK, and OB-IK+SC with the self-collision loss),
  after Qin et al. 2022.
- `save_adapter` / `load_adapter`: checkpoints validated against the hand.
- Their held-out evaluation (key point residual, self-collision rate) is `crossgrasp.eval.adapter.evaluate_adapter`.

Modules: `learned` (the network), `requests` (adapter inputs: FK key points, `sample_requests`, the request pool),
`contacts` (requests whose exact change penetrates), `losses` (L_point, L_self), `train` (settings, loop),
`recipe` (transfer recipes), `transfer` (`run_transfer`: a new hand's adapter from a recipe, `crossgrasp transfer`),
`optim_ik`, `checkpoint`.

All share the interface of `crossgrasp.hands.jacobian.JacobianAdapter`: `adapter(qpos (B, C), key_points (B, 2K+1, 3),
displacement (B, K, 2, 3)) -> dq (B, C)`, so any of them plugs into `crossgrasp.transforms.AdapterTransform`.

Example:
    >>> from crossgrasp.hands import load_hand
    >>> from crossgrasp.adaptation import LearnedAdapter
    >>> LearnedAdapter(load_hand("shadow")).input_dim  # C + 3 (2K+1) + 6K
    81
"""

from __future__ import annotations

from crossgrasp.adaptation.checkpoint import load_adapter, save_adapter
from crossgrasp.adaptation.learned import LearnedAdapter
from crossgrasp.adaptation.optim_ik import OptimisationIK
from crossgrasp.adaptation.requests import FingerKeyPoints, Requests, sample_requests
from crossgrasp.adaptation.train import TrainSettings, train_adapter

__all__ = [
    "FingerKeyPoints",
    "LearnedAdapter",
    "OptimisationIK",
    "Requests",
    "TrainSettings",
    "load_adapter",
    "sample_requests",
    "save_adapter",
    "train_adapter",
]
