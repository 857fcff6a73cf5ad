"""A learned map completion: a small U-Net that predicts, from a SLAM map, what its unknown
cells hold (free, wall, or outside the plan), trained on the generator's train plans.

    python analysis/map_completion.py collect --family rooms --plans 0:300 \
        --out runs/completion/rooms [--set env.lidar.max_range=2]
    python analysis/map_completion.py fit --data runs/completion/rooms [MORE ...] \
        --out analysis/weights/completion.pt [--epochs 6 --seed 0 --wall-weight 1]
    python analysis/map_completion.py check --data runs/completion/rooms_check \
        --completion analysis/weights/completion.pt [--wall-weights 1 2 4]

``collect`` runs nearest frontier once on each plan (the known-plan routes' protocol,
``analysis/known_plan_route.py``) and keeps the SLAM map every ``--every`` control steps with
the true plan in the map's frame, one ``<plan>.npz`` a plan, written when its episode ends
(plans already there are skipped). The maps are kept at ``--cell`` m (0.1): a
coarse cell is a wall where any of its fine cells is, else free where any is, else unknown
(the truth's third class, outside, where neither). The folder keeps ``--set``'s changes
(``protocol.json``); adding to a folder collected with others is refused.

``fit`` trains :class:`CompletionNet` with cross-entropy on the unknown cells within
``--reach`` m of a known one, each map in one of its eight flips and quarter turns at random
and cut to a ``--crop`` window around a scored cell, with the plans of every 10th index held
out as check (whole maps). It prints each epoch's check figures (loss, accuracy against
calling every cell free, each class's recall) and writes the epoch of least check loss to
``--out`` as soon as it is made; ``--wall-weight`` weighs the wall cells' loss. ``check``
prints a fit's figures over every plan of collected folders (with each class's precision),
its classes chosen with each of ``--wall-weights`` (``algo.wall_weight``: a wall is called
where its probability times the weight is the largest). The network and its loader for the tours
(:class:`~mapexplore.agents.completion.Completion`: ``algo=completion_tour`` and
``analysis/predicted_plan_route.py --completion``) are in ``mapexplore/agents/completion.py``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
import torch
from scipy import ndimage
from torch import nn

sys.path.insert(0, str(Path(__file__).resolve().parent))
from rollout_bound import add_set_arg, config, drive, hold_protocol, make

from mapexplore.agents.completion import (
    CLASSES,
    Completion,
    CompletionNet,
    choose,
    coarsen,
    one_hot,
)
from mapexplore.errors import CheckpointError
from mapexplore.slam.grid import FREE, OCCUPIED, UNKNOWN


def truth_classes(plan, factor: int) -> np.ndarray:
    """The true plan's class index a coarse cell (:data:`CLASSES`)."""
    ternary = np.full(plan.free_mask.shape, UNKNOWN, dtype=np.int8)
    ternary[plan.free_mask] = FREE
    ternary[plan.wall_mask] = OCCUPIED
    coarse = coarsen(ternary, factor)
    return np.select([coarse == FREE, coarse == OCCUPIED], [0, 1], 2).astype(np.int8)


# ---------------------------------------------------------------------------- collect
def collect(family: str, plans: range, every: int, cell: float, out: Path,
            overrides=()) -> None:  # fmt: skip
    """One nearest-frontier episode a plan; its maps every ``every`` steps and the truth."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from mapexplore.floorplan.sources import open_source

    torch.set_num_threads(1)
    cfg, params = config(overrides)
    out.mkdir(parents=True, exist_ok=True)
    for i in plans:
        target = out / f"{i}.npz"
        if target.exists():
            continue
        name = f"gen:{family}/train/{i}"
        env, explorer, steps = make(cfg, params, name)
        factor = round(cell / explorer.grid.resolution)
        maps, count = [], [0]

        def before(env, td, maps=maps, count=count, factor=factor) -> None:
            if count[0] % every == 0:
                maps.append(coarsen(td.get("slam_map").numpy().astype(np.int8), factor))
            count[0] += 1

        explorer.before = before
        start = time.perf_counter()
        td = env.reset()
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            explorer.reset()
            drive(env, explorer, td, steps)
        truth = truth_classes(open_source(name).plan.in_frame(explorer.grid), factor)
        part = target.with_suffix(".part.npz")
        np.savez_compressed(part, maps=np.stack(maps), truth=truth, factor=factor)
        part.rename(target)
        print(f"{name}: {len(maps)} maps, {time.perf_counter() - start:.1f} s", flush=True)


# ---------------------------------------------------------------------------- fit
def collected(folders: list[Path]) -> tuple[list, int]:
    """``(plans, factor)``: ``(index, maps, truth)`` of each plan of the collected
    ``folders``, and their coarse cell's factor."""
    plans, factors = [], set()
    for data in folders:
        for f in sorted(data.glob("*.npz"), key=lambda p: int(p.name.split(".")[0])):
            if f.name.endswith(".part.npz"):
                continue
            blob = np.load(f)
            factors.add(int(blob["factor"]))
            plans.append((int(f.name.split(".")[0]), blob["maps"], blob["truth"]))
    if len(factors) > 1:
        raise SystemExit(f"the folders' maps have different cells: factors {sorted(factors)}")
    if not plans:
        raise SystemExit(f"{', '.join(map(str, folders))}: no collected maps")
    return plans, factors.pop()


def load(folders: list[Path]) -> tuple[list, list, int]:
    """``(train, check, factor)``: lists of ``(maps, truth)`` a plan of the collected
    ``folders``, the plans of every 10th index the check, and their coarse cell's factor."""
    plans, factor = collected(folders)
    check = [(maps, truth) for i, maps, truth in plans if i % 10 == 0]
    train = [(maps, truth) for i, maps, truth in plans if i % 10]
    if not train or not check:
        raise SystemExit(f"{', '.join(map(str, folders))}: too few plans (need train plans "
                         "and a check plan, of every 10th index)")  # fmt: skip
    return train, check, factor


def sample(maps: np.ndarray, truth: np.ndarray, j: int, reach: float, cell: float,
           turn: int = 0) -> tuple[torch.Tensor, torch.Tensor]:  # fmt: skip
    """Map ``j``'s input and its target (class index; -100 where the loss skips: known
    cells and unknown ones beyond ``reach`` m), turned by ``turn`` (0..7)."""
    m = maps[j]
    known = m != UNKNOWN
    near = ndimage.distance_transform_edt(~known) * cell <= reach
    target = np.where(~known & near, truth, -100).astype(np.int64)
    x, y = one_hot(m), torch.as_tensor(target)
    if turn & 4:
        x, y = x.flip(-1), y.flip(-1)
    return torch.rot90(x, turn & 3, (-2, -1)), torch.rot90(y, turn & 3, (-2, -1))


def crop(x: torch.Tensor, y: torch.Tensor, side: int, rng) -> tuple[torch.Tensor, torch.Tensor]:
    """A ``side`` x ``side`` window of a sample (or all of a smaller map) around one of
    its scored cells, drawn by ``rng``."""
    scored = torch.nonzero(y != -100)
    if not len(scored):
        return x, y
    r, c = (int(v) for v in scored[int(rng.integers(len(scored)))])
    h, w = y.shape
    r0 = min(max(r - side // 2, 0), max(h - side, 0))
    c0 = min(max(c - side // 2, 0), max(w - side, 0))
    return x[:, r0 : r0 + side, c0 : c0 + side], y[r0 : r0 + side, c0 : c0 + side]


def batches(plans, reach: float, cell: float, size: int, rng, augment: bool, side: int = 0):
    """Shuffled batches of :func:`sample`, padded to the batch's largest map; with
    ``augment``, each turned at random and cut to a ``side`` window (0: whole)."""
    items = [(p, j) for p, (maps, _) in enumerate(plans) for j in range(len(maps))]
    order = rng.permutation(len(items))
    for s in range(0, len(order), size):
        xs, ys = [], []
        for n in order[s : s + size]:
            p, j = items[n]
            turn = int(rng.integers(8)) if augment else 0
            x, y = sample(*plans[p], j, reach, cell, turn)
            if augment and side:
                x, y = crop(x, y, side, rng)
            xs.append(x)
            ys.append(y)
        h, w = max(x.shape[1] for x in xs), max(x.shape[2] for x in xs)
        xb = torch.zeros(len(xs), 3, h, w)
        xb[:, 2] = 1.0  # padding is unknown
        yb = torch.full((len(ys), h, w), -100, dtype=torch.int64)
        for b, (x, y) in enumerate(zip(xs, ys, strict=True)):
            xb[b, :, : x.shape[1], : x.shape[2]] = x
            yb[b, : y.shape[0], : y.shape[1]] = y
        yield xb, yb


def evaluate(net: CompletionNet, plans, reach: float, cell: float,
             wall_weight: float = 1.0) -> dict[str, float]:  # fmt: skip
    """Over the scored cells of ``plans``, each cell's class chosen with ``wall_weight``
    (:func:`~mapexplore.agents.completion.choose`): the mean cross-entropy (``loss``), the
    share classed right (``accuracy``), each class's share (``share_free`` is the accuracy
    of calling every cell free), the share of each class's cells classed right
    (``recall_free``, ...) and of the cells called each class that are
    (``precision_free``, ...)."""
    loss = 0.0
    count, right = torch.zeros(len(CLASSES)), torch.zeros(len(CLASSES))
    called = torch.zeros(len(CLASSES))
    net.eval()
    with torch.no_grad():
        for xb, yb in batches(plans, reach, cell, 16, np.random.default_rng(0), False):
            logits = net(xb)
            scored = yb != -100
            if scored.any():
                loss += float(nn.functional.cross_entropy(logits, yb, reduction="sum"))
                guess = choose(logits, wall_weight)
                truth, hit = yb[scored], (guess == yb)[scored]
                called += torch.bincount(guess[scored], minlength=len(CLASSES))
                count += torch.bincount(truth, minlength=len(CLASSES))
                right += torch.bincount(truth[hit], minlength=len(CLASSES))
    net.train()
    total = max(float(count.sum()), 1.0)
    out = {"loss": loss / total, "accuracy": float(right.sum()) / total}
    for k, name in enumerate(CLASSES):
        out[f"share_{name}"] = float(count[k]) / total
        out[f"recall_{name}"] = float(right[k]) / max(float(count[k]), 1.0)
        out[f"precision_{name}"] = float(right[k]) / max(float(called[k]), 1.0)
    return out


def report(epoch: int, m: dict[str, float]) -> str:
    """One line of :func:`evaluate`'s figures."""
    recall = ", ".join(f"{name} {m[f'recall_{name}']:.3f}" for name in CLASSES)
    return (f"epoch {epoch}: check loss {m['loss']:.4f}, accuracy {m['accuracy']:.3f} "
            f"(all free {m['share_free']:.3f}); recall {recall}")  # fmt: skip


def fit(data: list[Path], out: Path, epochs: int, seed: int, reach: float, width: int,
        depth: int, lr: float, size: int, side: int = 0, threads: int = 1,
        wall_weight: float = 1.0) -> None:  # fmt: skip
    """Fit a :class:`CompletionNet`; ``wall_weight`` weighs the wall cells' loss against
    the others' (1: plain cross-entropy)."""
    from tqdm import tqdm

    torch.set_num_threads(threads)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    train, check, factor = load(data)
    cell = 0.05 * factor
    net = CompletionNet(width, depth)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    weight = torch.ones(len(CLASSES))
    weight[CLASSES.index("wall")] = wall_weight
    best = math.inf
    print(report(0, evaluate(net, check, reach, cell)), flush=True)
    n_maps = sum(len(m) for m, _ in train)
    for epoch in range(1, epochs + 1):
        bar = tqdm(batches(train, reach, cell, size, rng, True, side), total=-(-n_maps // size),
                   desc=f"epoch {epoch}", leave=False)  # fmt: skip
        for xb, yb in bar:
            loss = nn.functional.cross_entropy(net(xb), yb, weight=weight)
            opt.zero_grad()
            loss.backward()
            opt.step()
            bar.set_postfix(loss=f"{loss.item():.3f}")
        m = evaluate(net, check, reach, cell)
        print(report(epoch, m), flush=True)
        if m["loss"] < best:  # kept at once, so a stopped fit keeps its best epoch
            best = m["loss"]
            out.parent.mkdir(parents=True, exist_ok=True)
            part = out.with_name(out.name + ".part")
            torch.save({"state_dict": net.state_dict(), "width": width, "depth": depth,
                        "factor": factor, "reach": reach, "check": m, "epoch": epoch,
                        "seed": seed, "wall_weight": wall_weight}, part)  # fmt: skip
            part.replace(out)
            print(f"kept epoch {epoch}: {out}", flush=True)


# ---------------------------------------------------------------------------- check
def check(data: list[Path], completion: Path, weights: list[float], reach: float) -> list[dict]:
    """:func:`evaluate`'s figures for a fitted ``completion`` over every plan of the
    collected ``data`` folders, one row a wall weight."""
    plans, factor = collected(data)
    plans = [(maps, truth) for _, maps, truth in plans]
    try:
        fitted = Completion(completion)
    except CheckpointError as exc:
        raise SystemExit(str(exc)) from None
    if factor != fitted.factor:
        raise SystemExit(f"{completion}'s cells are not the collected maps' cells")
    rows = []
    for weight in weights:
        m = evaluate(fitted.net, plans, reach, 0.05 * fitted.factor, weight)
        rows.append({"wall_weight": weight, **m})
        print(f"wall weight {weight:g}: accuracy {m['accuracy']:.3f}; recall "
              + ", ".join(f"{n} {m[f'recall_{n}']:.3f}" for n in CLASSES)
              + "; precision " + ", ".join(f"{n} {m[f'precision_{n}']:.3f}" for n in CLASSES),
              flush=True)  # fmt: skip
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    c = sub.add_parser("collect", help="SLAM maps and truth from nearest-frontier episodes")
    c.add_argument("--family", default="rooms")
    c.add_argument("--plans", default="0:300", help="train plan indices START:STOP[:STEP]")
    c.add_argument("--every", type=int, default=25, help="control steps between maps")
    c.add_argument("--cell", type=float, default=0.1, help="the kept maps' cell (m)")
    c.add_argument("--out", type=Path, required=True)
    add_set_arg(c)
    f = sub.add_parser("fit", help="train the completion network on collected maps")
    f.add_argument("--data", type=Path, nargs="+", required=True, help="collected folders")
    f.add_argument("--out", type=Path, required=True)
    f.add_argument("--epochs", type=int, default=6)
    f.add_argument("--seed", type=int, default=0)
    f.add_argument("--reach", type=float, default=3.0, help="scored cells' reach (m)")
    f.add_argument("--width", type=int, default=16)
    f.add_argument("--depth", type=int, default=3)
    f.add_argument("--lr", type=float, default=1e-3)
    f.add_argument("--batch", type=int, default=16)
    f.add_argument("--crop", type=int, default=64, help="training windows' side (cells; 0: whole)")
    f.add_argument("--threads", type=int, default=1, help="torch threads")
    f.add_argument("--wall-weight", type=float, default=1.0,
                   help="the wall cells' loss weight against the others'")  # fmt: skip
    k = sub.add_parser("check", help="a fitted completion's figures on collected maps")
    k.add_argument("--data", type=Path, nargs="+", required=True, help="collected folders")
    k.add_argument("--completion", type=Path, required=True, help="a fit's file")
    k.add_argument("--wall-weights", type=float, nargs="+", default=[1.0])
    k.add_argument("--reach", type=float, default=3.0, help="scored cells' reach (m)")
    args = parser.parse_args(argv)
    if args.command == "check":
        if min(args.wall_weights) <= 0:
            parser.error("--wall-weights must be > 0")
        check(args.data, args.completion, args.wall_weights, args.reach)
    elif args.command == "collect":
        try:
            plans = range(*(int(v) for v in args.plans.split(":")))
        except (TypeError, ValueError):
            parser.error(f"--plans: START:STOP[:STEP], not {args.plans!r}")
        if args.plans.count(":") not in (1, 2):
            parser.error(f"--plans: START:STOP[:STEP], not {args.plans!r}")
        if args.every < 1 or args.cell < 0.05:
            parser.error("--every must be ≥ 1 and --cell ≥ 0.05 m (the map's cell)")
        have = args.out.is_dir() and any(args.out.glob("*.npz"))
        hold_protocol(parser, args.out, args.set, reads=have, writes=False)
        args.out.mkdir(parents=True, exist_ok=True)
        hold_protocol(parser, args.out, args.set, reads=False, writes=True)
        collect(args.family, plans, args.every, args.cell, args.out, args.set)
    else:
        for folder in args.data:
            if not folder.is_dir():
                parser.error(f"--data: {folder} is not a folder of collected maps")
        if args.wall_weight <= 0:
            parser.error("--wall-weight must be > 0")
        fit(args.data, args.out, args.epochs, args.seed, args.reach, args.width, args.depth,
            args.lr, args.batch, args.crop, args.threads, args.wall_weight)  # fmt: skip


if __name__ == "__main__":
    main()
