"""Learned-simulator step time (graph building + network) and peak memory against particle count.

The stirring scene (pot + stick + floor) with 1K-16K particles, for the Full and Ablated models
(or any registered ones), plus the split first layer of the edge MLPs against the concatenated
form. JSON + a printed table::

    python benchmarks/step.py [--models full ablated] [--sizes 1000 2000 4000 8000 16000] [--latent 128 --steps 10]
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import argparse  # noqa: E402
import json  # noqa: E402
from pathlib import Path  # noqa: E402

from fluidmanip.experiments.timing import benchmark, table  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="*", default=["full", "ablated"])
    ap.add_argument("--sizes", type=int, nargs="*", default=[1000, 2000, 4000, 8000, 16000])
    ap.add_argument("--latent", type=int, default=128)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/step.json"))
    args = ap.parse_args()
    result = benchmark(args.models, args.sizes, args.latent, args.steps, args.device, args.repeats)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".tmp")
    tmp.write_text(json.dumps(result, indent=1))
    os.replace(tmp, args.out)
    print(table(result))


if __name__ == "__main__":
    main()
