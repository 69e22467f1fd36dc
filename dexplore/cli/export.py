"""dexplore-export: write a run's policy (a dexplore-train teacher or a dexplore-distill vision
student) as one ONNX or TorchScript file (input normalizers, the network, the action filter and
joint-target mapping) with a JSON manifest, for dexplore.deploy."""

from __future__ import annotations

from pathlib import Path

from .errors import CliParser


def main(argv: list[str] | None = None) -> int:
    from .errors import run_cli

    return run_cli("dexplore-export", lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    from dexplore.deploy.export import FORMATS, export_run

    p = CliParser(prog="dexplore-export", description=(__doc__ or "").split("\n\n")[0])
    p.add_argument("run", type=Path, help="run folder (its latest checkpoint) or a checkpoint file: a dexplore-train or a dexplore-distill run")
    p.add_argument("--format", choices=FORMATS, default="onnx")
    p.add_argument("--out", type=Path, default=None, help="export folder (default: RUN/export-FORMAT); must not exist")
    p.add_argument("--config", type=Path, default=None,
                   help="the run's train_config.json (for a checkpoint file kept outside its run)")
    a = p.parse_args(argv)
    out = export_run(a.run, a.format, a.out, a.config)
    print(f"dexplore-export: wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
