#!/usr/bin/env python3
"""Open a dataset directory with LagrangeBench's own reader, `H5Dataset`.

    python3 scripts/lagrangebench_open.py DATA.py DATASET_DIR [--input 6] [--rollout 20]

DATA.py is LagrangeBench's `lagrangebench/data/data.py` (from a clone of
github.com/tumaer/lagrangebench, or the installed package). Its module-level imports of
torch, jax, wget and `lagrangebench.utils` are replaced by small stand-ins (torch's
`Dataset` base class, numpy for `jax.numpy`, `NodeType`), so the reader runs without
LagrangeBench's GPU stack; the reading itself is LagrangeBench's code. For each split the
script builds `H5Dataset(split, DATASET_DIR, input_seq_length, extra_seq_length)` (train:
the pushforward-free windows of input + 1 frames; valid/test: windows of input + rollout
frames, as LagrangeBench evaluates), reads the first and the last sample, checks their
shapes and that they are finite, and prints one JSON line per split. Needs h5py and numpy.
"""

import argparse
import importlib.util
import json
import sys
import types

import numpy as np


def stand_ins():
    torch = types.ModuleType("torch")
    torch_utils = types.ModuleType("torch.utils")
    torch_data = types.ModuleType("torch.utils.data")
    torch_data.Dataset = object
    torch.utils = torch_utils
    torch_utils.data = torch_data
    jax = types.ModuleType("jax")
    jax.numpy = np
    wget = types.ModuleType("wget")
    lb = types.ModuleType("lagrangebench")
    lb_utils = types.ModuleType("lagrangebench.utils")

    class NodeType:
        PAD_VALUE = -1
        FLUID = 0

    lb_utils.NodeType = NodeType
    lb.utils = lb_utils
    sys.modules.update(
        {
            "torch": torch,
            "torch.utils": torch_utils,
            "torch.utils.data": torch_data,
            "jax": jax,
            "jax.numpy": np,
            "wget": wget,
            "lagrangebench": lb,
            "lagrangebench.utils": lb_utils,
        }
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data_py")
    ap.add_argument("dataset")
    ap.add_argument("--input", type=int, default=6)
    ap.add_argument("--rollout", type=int, default=20)
    ap.add_argument("--name", default=None, help="dataset name (default: from the path)")
    ap.add_argument("--splits", default="train,valid,test", help="comma-separated splits to open")
    args = ap.parse_args()
    stand_ins()
    spec = importlib.util.spec_from_file_location("lb_data", args.data_py)
    data = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(data)
    ok = True
    for split in args.splits.split(","):
        extra = 0 if split == "train" else args.rollout
        try:
            ds = data.H5Dataset(
                split,
                args.dataset,
                name=args.name,
                input_seq_length=args.input,
                extra_seq_length=extra,
            )
            first, types_ = ds[0]
            last, _ = ds[len(ds) - 1]
            want = args.input + 1 if split == "train" else None
            frames = first.shape[1]
            good = (
                first.shape[0] == ds.metadata["num_particles_max"]
                and first.shape[2] == ds.metadata["dim"]
                and (want is None or frames == want)
                and np.isfinite(first).all()
                and np.isfinite(last).all()
            )
            ok &= bool(good)
            print(
                json.dumps(
                    {
                        "split": split,
                        "ok": bool(good),
                        "samples": int(len(ds)),
                        "trajectories": len(ds.traj_keys),
                        "sequence_length": int(ds.sequence_length),
                        "sample_shape": list(first.shape),
                        "particle_types": sorted(set(int(t) for t in types_)),
                    }
                )
            )
        except Exception as e:  # report every split, then fail
            ok = False
            print(json.dumps({"split": split, "ok": False, "error": f"{type(e).__name__}: {e}"}))
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
