"""The references every evaluation puts beside the learned models, by name.

A reference turns an episode file into a rollout file (the stage every learned model goes through), so
the evaluation reads files only and scores references exactly as it scores models:

* ``static``, ``carried``, ``ballistic`` (:mod:`fluidmanip.trivial.predictors`, kind ``trivial``): predictors
  with nothing learned, rolled out by :func:`fluidmanip.rollout.rollout_file` from the same copied frames
  0..H and recorded controls as a learned model. A learned number worse than one of these is flagged.
* ``chaos_floor`` (:mod:`fluidmanip.trivial.chaos`, kind ``floor``): the ground truth against itself rerun from
  a frame 0 perturbed by 1 % of the spacing.

Suites and experiments call :func:`reference_rollouts`; a new reference is one :func:`register` call.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from fluidmanip.typed_config import from_dict
from fluidmanip.data.episodes import EpisodeFile
from fluidmanip.errors import ConfigError
from fluidmanip.groundtruth.params import PBFParams
from fluidmanip.rollout import PredictorKind, rollout_file
from fluidmanip.trivial import chaos
from fluidmanip.trivial.predictors import PREDICTORS, Ballistic

# write(data, out, frames, episodes, device, teacher_forced) -> the rollout file written
Writer = Callable[[Path, Path, "int | None", "list[int] | None", str, bool], Path]


@dataclass(frozen=True)
class Reference:
    """A named reference: what it is, its kind, and how it writes its rollout file of an episode file."""

    name: str
    description: str
    kind: PredictorKind
    write: Writer
    teacher_forced: bool = True  # it can also predict one step from every true state (experiments' one-step measures)


REFERENCES: dict[str, Reference] = {}


def register(reference: Reference) -> Reference:
    REFERENCES[reference.name] = reference
    return reference


def _predictor_writer(name: str) -> Writer:
    def write(data: Path, out: Path, frames: int | None, episodes: list[int] | None, device: str = "cpu",
              teacher_forced: bool = False) -> Path:
        with EpisodeFile(data) as ef:
            meta = ef.meta
        cls = PREDICTORS[name]
        if cls is Ballistic:
            # Particles stop on a floor where the ground truth rests them: r_s above it.
            clearance = from_dict(PBFParams, meta["solver"]).rest_separation
            sim = Ballistic(float(meta["dt"]), tuple(float(g) for g in meta["gravity"]), clearance)
        else:
            sim = cls(float(meta["dt"]))
        return rollout_file(sim, data, out, model_name=name, episodes=episodes, frames=frames, progress=False,
                            teacher_forced=teacher_forced, kind=PredictorKind.TRIVIAL)

    return write


def _chaos_writer(data: Path, out: Path, frames: int | None, episodes: list[int] | None, device: str = "cpu",
                  teacher_forced: bool = False) -> Path:
    return chaos.chaos_file(data, out, frames=frames, episodes=episodes, device=device)


for _name, _cls in PREDICTORS.items():
    register(Reference(_name, _cls.description, PredictorKind.TRIVIAL, _predictor_writer(_name)))
register(Reference(chaos.NAME, f"the ground truth rerun from frame 0 moved by {100 * chaos.NOISE:g} % of the spacing",
                   PredictorKind.FLOOR, _chaos_writer, teacher_forced=False))


def check_model_names(names) -> None:
    """Learned models may not take a reference's name (their rows would be confused)."""
    taken = sorted(set(names) & set(REFERENCES))
    if taken:
        raise ConfigError(f"model name {taken[0]!r} is a reference's; rename the model (references: {', '.join(REFERENCES)})")


def reference_rollouts(data: str | Path, out_dir: str | Path, stem: str, frames: int | None = None,
                       episodes: list[int] | None = None, device: str = "cpu", teacher_forced: bool = False,
                       names: list[str] | None = None, keep: bool = True,
                       cached: Callable[[Path], bool] | None = None) -> dict[str, Path]:
    """Rollout files ``out_dir/<name>-<stem>.h5`` of the references (all, or ``names``) on episodes of ``data``.

    With ``keep`` an existing file is kept (as a suite keeps its models' rollouts: a rerun redoes only what is
    missing); without, every file is rewritten (as the experiments redo theirs). ``teacher_forced`` writes
    one-step predictions and skips references that cannot make them (the chaos floor). With ``keep``, a missing
    file for which ``cached(path)`` is true is not written either (a suite that kept its table row instead).
    """
    unknown = [n for n in names or [] if n not in REFERENCES]
    if unknown:
        raise ConfigError(f"unknown reference {unknown[0]!r}; choose from {', '.join(REFERENCES)}")
    out = {}
    for name, ref in REFERENCES.items():
        if (names is not None and name not in names) or (teacher_forced and not ref.teacher_forced):
            continue
        path = Path(out_dir) / f"{name}-{stem}.h5"
        if not (keep and (path.exists() or (cached is not None and cached(path)))):
            ref.write(Path(data), path, frames, episodes, device, teacher_forced)
        out[name] = path
    return out
