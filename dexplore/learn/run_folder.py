"""A run folder: what ``dexplore-train`` writes (``train_config.json``, ``checkpoints/``,
metrics, evaluation, plots), how to tell whether a folder holds a run, and how to find a
run's checkpoint and task settings from a folder or a checkpoint file."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Sequence

from dexplore.learn.errors import CheckpointError, RunFolderError

__all__ = ["RUN_FILES", "RUN_FOLDERS", "held_run", "claim_run_folder", "resolve_run"]

RUN_FILES = ("metrics.jsonl", "train_config.json", "provenance.json", "config.json")
"""Files of a run folder (beside the folders RUN_FOLDERS) that ``--overwrite`` deletes."""
RUN_FOLDERS = ("checkpoints", "eval", "plots", "tensorboard")


def held_run(run_dir: Path) -> list[str]:
    """What of a previous run ``run_dir`` holds (its metrics, checkpoints, configs): [] if none."""
    run_dir = Path(run_dir)
    found = [name for name in RUN_FILES if (run_dir / name).is_file()]
    checkpoints = len(list((run_dir / "checkpoints").glob("model_*.pt")))
    if checkpoints:
        found.append(f"{checkpoints} checkpoint(s)")
    return found


def claim_run_folder(run_dir: Path, overwrite: bool, prog: str, *, files: Sequence[str] = RUN_FILES,
                     delete: bool = True) -> None:
    """Refuse a fresh run in ``run_dir`` when it holds one (:func:`held_run`, or any of ``files``):
    RunFolderError ``RUN already holds a run (...)`` naming --resume / --overwrite / --run-dir.

    With ``overwrite`` it deletes that run's ``files`` and RUN_FOLDERS, and only those, and says
    so on stdout as ``prog: --overwrite: ...``; ``delete=False`` (every rank but 0 of a
    multi-process run) checks without deleting."""
    run_dir = Path(run_dir)
    held = held_run(run_dir)
    found = held + [f for f in files if (run_dir / f).is_file() and f not in held]
    if not found:
        return
    if not overwrite:
        raise RunFolderError(f"{run_dir} already holds a run ({', '.join(found)}): pass --resume {run_dir} to "
                             f"continue it, --overwrite to replace it, or another --run-dir")
    if not delete:
        return
    for name in files:
        (run_dir / name).unlink(missing_ok=True)
    for name in RUN_FOLDERS:
        if (run_dir / name).is_dir():
            shutil.rmtree(run_dir / name)
    print(f"{prog}: --overwrite: deleted the previous run in {run_dir} ({', '.join(found)})", flush=True)


def resolve_run(target: Path, config: Path | None = None):
    """A run folder (its latest checkpoint) or a checkpoint file -> (run folder, checkpoint
    path, the run's TrainConfig). The task settings come from the run's ``train_config.json``
    (RUN/ for a folder, the folder above ``checkpoints/`` for a file), or from ``config`` when
    given: a checkpoint kept outside its run (a policy file from ``export_policy``) needs it,
    since checkpoints hold the learner's configs only. Raises, naming the file: CheckpointError
    when there is no checkpoint, RunFolderError when the run's ``train_config.json`` is missing,
    PresetError when ``config`` is missing or the config holds an invalid value."""
    from dexplore.learn.checkpoint import latest_checkpoint
    from dexplore.learn.train_config import PresetError, config_from_json

    target = Path(target)
    run_dir = target if target.is_dir() else target.parent.parent
    ckpt = latest_checkpoint(target / "checkpoints") if target.is_dir() else target
    if ckpt is None or not Path(ckpt).is_file():
        raise CheckpointError(f"no checkpoint found at {target}")
    if config is not None:
        cfg_path = Path(config)
        if not cfg_path.is_file():
            raise PresetError(f"--config {cfg_path}: no such file")
    else:
        cfg_path = run_dir / "train_config.json"
        if not cfg_path.is_file():
            where = ("" if target.is_dir() or target.parent.name == "checkpoints"
                     else f"{target} is not in a run folder (RUN/checkpoints/NAME.pt): ")
            raise RunFolderError(f"{where}{cfg_path.resolve()} not found (the run's task settings); "
                                 f"pass --config RUN/train_config.json")
    cfg = config_from_json(cfg_path.read_text(), str(cfg_path))
    try:  # a hand-written or damaged file fails here, before anything is built
        cfg.validate()
    except ValueError as e:
        raise PresetError(f"{cfg_path}: {e}") from None
    return run_dir, Path(ckpt), cfg
