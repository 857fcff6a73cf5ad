"""Replay buffers the agents share."""

from __future__ import annotations

import torch
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer


def uniform_buffer(size: int, batch_size: int, device: torch.device) -> TensorDictReplayBuffer:
    """Uniform sampling of ``batch_size`` transitions from the last ``size``."""
    return TensorDictReplayBuffer(
        storage=LazyTensorStorage(size, device=device), batch_size=batch_size
    )
