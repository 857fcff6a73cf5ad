"""A learned map completion: a small U-Net that predicts, from a SLAM map, what its unknown
cells hold (free, wall, or outside the plan).

``analysis/map_completion.py`` collects its training maps and fits it; :class:`Completion`
loads a fit for the tour explorer (``algo=completion_tour``, :mod:`mapexplore.agents.tour`).
The network reads the map on cells ``factor`` times the map's (:func:`coarsen`), as three
one-hot channels (:func:`one_hot`), and gives three class logits a cell (:data:`CLASSES`).
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import torch
from torch import nn

from mapexplore.errors import CheckpointError
from mapexplore.slam.grid import FREE, OCCUPIED, UNKNOWN

#: The truth's classes, and the coarse map's channels (one-hot of free, wall, unknown).
CLASSES = ("free", "wall", "outside")


def coarsen(ternary: np.ndarray, factor: int) -> np.ndarray:
    """The ternary map on cells ``factor`` times as large: wall where any fine cell is a
    wall, else free where any is free, else unknown."""
    h, w = ternary.shape
    hp, wp = -(-h // factor) * factor, -(-w // factor) * factor
    pad = np.full((hp, wp), UNKNOWN, dtype=np.int8)
    pad[:h, :w] = ternary
    blocks = pad.reshape(hp // factor, factor, wp // factor, factor)
    wall = (blocks == OCCUPIED).any(axis=(1, 3))
    free = (blocks == FREE).any(axis=(1, 3))
    out = np.full(wall.shape, UNKNOWN, dtype=np.int8)
    out[free] = FREE
    out[wall] = OCCUPIED
    return out


def one_hot(coarse: np.ndarray) -> torch.Tensor:
    """The network's input ``(3, h, w)``: free, wall and unknown channels."""
    t = torch.as_tensor(coarse)
    return torch.stack([t == FREE, t == OCCUPIED, t == UNKNOWN]).float()


class CompletionNet(nn.Module):
    """A U-Net of ``depth`` levels, ``width`` channels at the top, doubling a level: three
    input channels (:func:`one_hot`) to three class logits a cell."""

    def __init__(self, width: int = 16, depth: int = 3) -> None:
        super().__init__()
        self.width, self.depth = int(width), int(depth)

        def block(c_in: int, c_out: int) -> nn.Sequential:
            return nn.Sequential(
                nn.Conv2d(c_in, c_out, 3, padding=1), nn.ReLU(),
                nn.Conv2d(c_out, c_out, 3, padding=1), nn.ReLU(),
            )  # fmt: skip

        chans = [width * 2**i for i in range(depth + 1)]
        self.down = nn.ModuleList([block(3, chans[0])])
        self.down.extend(block(chans[i], chans[i + 1]) for i in range(depth))
        self.up = nn.ModuleList(
            nn.ConvTranspose2d(chans[i + 1], chans[i], 2, stride=2) for i in range(depth)
        )
        self.merge = nn.ModuleList(block(2 * chans[i], chans[i]) for i in range(depth))
        self.head = nn.Conv2d(chans[0], len(CLASSES), 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h, w = x.shape[-2:]
        m = 2**self.depth
        x = nn.functional.pad(x, (0, -w % m, 0, -h % m), value=0.0)
        skips = []
        for i, block in enumerate(self.down):
            x = block(x if i == 0 else nn.functional.max_pool2d(x, 2))
            skips.append(x)
        for i in reversed(range(self.depth)):
            x = self.merge[i](torch.cat([self.up[i](x), skips[i]], dim=1))
        return self.head(x)[..., :h, :w]


#: The keys of a completion file (``analysis/map_completion.py fit`` writes them).
KEYS = ("state_dict", "width", "depth", "factor")


def choose(logits: torch.Tensor, wall_weight: float = 1.0) -> torch.Tensor:
    """Each cell's class from its logits (class on dim ``-3``): the most likely once the
    wall's probability is multiplied by ``wall_weight`` (1: the most likely class; 4 calls
    a wall where it is a quarter as likely as the likeliest class)."""
    if wall_weight != 1.0:
        logits = logits.clone()
        logits[..., CLASSES.index("wall"), :, :] += float(np.log(wall_weight))
    return logits.argmax(-3)


class Completion:
    """A fitted :class:`CompletionNet` (a file of ``analysis/map_completion.py fit``) as a
    predictor: called with a ternary SLAM map, it returns a plan-like namespace
    (``free_mask``, ``wall_mask``) on the map's own cells, each cell's class chosen with
    ``wall_weight`` (:func:`choose`). A file that is not one is a
    :class:`~mapexplore.errors.CheckpointError`."""

    def __init__(self, path: str | Path, wall_weight: float = 1.0) -> None:
        if not wall_weight > 0:
            raise ValueError(f"wall_weight must be > 0, not {wall_weight}")
        self.wall_weight = float(wall_weight)
        path = Path(path)
        if not path.is_file():
            raise CheckpointError(f"{path}: no such file (a map_completion.py fit's output)")
        try:
            blob = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as exc:  # a truncated or foreign file: say which and why
            raise CheckpointError(f"{path} is not a readable torch file: {exc}") from exc
        if not isinstance(blob, dict) or not set(KEYS) <= set(blob):
            raise CheckpointError(
                f"{path} is not a map completion (analysis/map_completion.py fit): it lacks "
                f"{', '.join(k for k in KEYS if not isinstance(blob, dict) or k not in blob)}"
            )
        self.path, self.factor = path, int(blob["factor"])
        self.net = CompletionNet(int(blob["width"]), int(blob["depth"]))
        try:
            self.net.load_state_dict(blob["state_dict"])
        except RuntimeError as exc:
            raise CheckpointError(f"{path}: its weights do not fit its network: {exc}") from exc
        self.net.eval()

    def classes(self, ternary: np.ndarray) -> np.ndarray:
        """The most likely class of each fine cell of ``ternary``."""
        with torch.no_grad():
            logits = self.net(one_hot(coarsen(ternary, self.factor))[None])[0]
        best = choose(logits, self.wall_weight).numpy()
        fine = np.repeat(np.repeat(best, self.factor, axis=0), self.factor, axis=1)
        return fine[: ternary.shape[0], : ternary.shape[1]]

    def __call__(self, ternary: np.ndarray) -> SimpleNamespace:
        best = self.classes(ternary)
        return SimpleNamespace(free_mask=best == 0, wall_mask=best == 1)


class Optimistic:
    """The predictor that knows nothing: every unknown cell is free."""

    def __call__(self, ternary: np.ndarray) -> SimpleNamespace:
        return SimpleNamespace(free_mask=np.ones(ternary.shape, dtype=bool),
                               wall_mask=np.zeros(ternary.shape, dtype=bool))  # fmt: skip
