"""The rollouts of a `rollout --out DIR` predictions.npz, for the analysis scripts."""
import sys

import numpy as np


def load_rollouts(path, dim):
    """`(pred, true)` position arrays `[T, N, dim]` of every trajectory in `path`, in
    trajectory order (`predicted_K` with its `truth_K`); exits with a message naming the
    file when it cannot be read, holds no rollout, or a pair's shapes disagree or have
    fewer than 2 frames."""
    try:
        z = np.load(path)
    except (OSError, ValueError) as e:
        sys.exit(f"{path}: {e}")
    keys = sorted((k for k in z.files if k.startswith("predicted_")), key=lambda k: int(k.split("_")[1]))
    if not keys:
        sys.exit(f"{path}: no predicted_K array (write it with rollout --out)")
    out = []
    for k in keys:
        truth = "truth_" + k[len("predicted_"):]
        if truth not in z.files:
            sys.exit(f"{path}: {k} has no {truth}")
        pred, true = z[k], z[truth]
        if pred.shape != true.shape or pred.ndim != 3 or pred.shape[-1] != dim or pred.shape[0] < 2:
            sys.exit(f"{path}: {k} of shape {pred.shape}, truth {true.shape}: needs [T >= 2, N, {dim}]")
        out.append((pred, true))
    return out


def frame_displacements(x, box):
    """Minimum-image differences of consecutive frames of `x` `[T, N, dim]` in the periodic
    box `box` (`[dim]`): `[T - 1, N, dim]`."""
    d = x[1:] - x[:-1]
    d -= box * np.round(d / box)
    return d
