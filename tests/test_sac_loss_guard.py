"""`ImmediateReachSACLoss` overrides private methods of TorchRL's `SACLoss` (no public hook replaces the TD target).

TorchRL has no public API for a critic target that leaves one reward term out of the bootstrap, so
`crossgrasp.training.loss.ImmediateReachSACLoss` overrides `SACLoss._compute_target_v2` and `qvalue_v2_loss` and calls
`_vmap_qnetworkN0`, `_reduce_loss` and `_maybe_get_priority_weight`. These tests fail loudly, naming the method, when
the installed torchrl changes any of them: re-read the new source, adapt crossgrasp/training/loss.py, then update the
fingerprints below.
"""

from __future__ import annotations

import hashlib
import inspect

import pytest
import torchrl
from torchrl.objectives import SACLoss

PINNED = "0.15.0"
FINGERPRINTS = {  # sha256 of each method's source in torchrl 0.15.0, first 16 hex digits
    "_compute_target_v2": "4f66b765a88dadf0",
    "qvalue_v2_loss": "3dc5dcccb37d59fd",
    "_reduce_loss": "edb8cb03034ef1b1",
    "_maybe_get_priority_weight": "c983b39f916c45a1",
}


def test_torchrl_is_the_pinned_version():
    assert torchrl.__version__ == PINNED, (
        f"torchrl {torchrl.__version__} is installed, crossgrasp pins {PINNED}: ImmediateReachSACLoss overrides "
        "private SACLoss methods; check them (tests/test_sac_loss_guard.py) before moving the pin"
    )


@pytest.mark.parametrize("name", sorted(FINGERPRINTS))
def test_the_overridden_sacloss_methods_are_unchanged(name):
    source = inspect.getsource(getattr(SACLoss, name))
    got = hashlib.sha256(source.encode()).hexdigest()[:16]
    assert got == FINGERPRINTS[name], (
        f"torchrl changed SACLoss.{name}, which ImmediateReachSACLoss overrides or calls: compare the new source "
        "with crossgrasp/training/loss.py, adapt it, then update FINGERPRINTS"
    )


def test_sacloss_still_builds_the_vmapped_critic_the_override_calls():
    assert "self._vmap_qnetworkN0 = " in inspect.getsource(SACLoss), (
        "SACLoss no longer defines _vmap_qnetworkN0, which ImmediateReachSACLoss calls"
    )
