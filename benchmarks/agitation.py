"""Agitation of rollout files: the liquid's motion in its jug's body frame, model against ground truth.

    python benchmarks/agitation.py ROLLOUT.h5 [ROLLOUT.h5 ...] [--out benchmarks/results/agitation.json]

Prints, per file and episode, the RMS displacement (mm / frame) at frames 30, 60, 120 and 240 for the ground
truth and the prediction, the means over the predicted frames and their ratio (1: the model churns no more
than the ground truth; fluidmanip.evaluation.agitation).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def main(argv=None) -> int:
    from fluidmanip.evaluation.agitation import agitation_file

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, default=None, help="JSON with every row")
    args = ap.parse_args(argv)
    missing = [str(p) for p in args.files if not p.is_file()]
    if missing:
        print(f"error: no rollout file {', '.join(missing)}; write one with `fluidmanip rollout`", file=sys.stderr)
        return 2
    rows = {str(p): agitation_file(p) for p in args.files}
    print("| file | episode | truth at 30 / 60 / 120 / 240 | model at 30 / 60 / 120 / 240 | truth mean | model mean | ratio |")
    print("|---|---|---|---|---|---|---|")
    fmt = lambda d: " / ".join(f"{v:.2f}" for v in d.values())  # noqa: E731
    for path, eps in rows.items():
        for name, r in eps.items():
            print(f"| {Path(path).name} | {name} | {fmt(r['truth'])} | {fmt(r['predicted'])} | {r['truth_mean']:.2f} | "
                  f"{r['predicted_mean']:.2f} | {r['ratio']:.1f} |")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        tmp = args.out.with_suffix(".tmp")
        tmp.write_text(json.dumps(rows, indent=1))
        os.replace(tmp, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
