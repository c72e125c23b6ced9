"""``gearbox-sim condition-study``: the crack detection study, its figures and docs/condition_monitoring.md."""

from __future__ import annotations

from pathlib import Path

from ..model.config import ConfigError, load_config
from .common import add_config_args

HELP = "pinion crack detection study: figures and docs/condition_monitoring.md"


def add_arguments(p) -> None:
    from ..studies.condition import STUDY_CONFIG_LABEL

    add_config_args(p, default_config=f"{STUDY_CONFIG_LABEL}, a loaded gearbox")
    p.add_argument("--out", type=Path, default=Path("docs/condition_monitoring"),
                   help="figure directory (default docs/condition_monitoring; the report goes beside it)")
    p.add_argument("--quick", action="store_true", help="20 revolutions a case and a shorter run-up (a fast check)")


def run(args) -> int:
    from ..studies.condition import STUDY_CONFIG_LABEL, STUDY_CONFIG_PATH, reproduce

    cfg = load_config(args.config or STUDY_CONFIG_PATH, args.overrides)
    if cfg["model"]["fidelity"] != "fe":
        raise ConfigError(f"model.fidelity: got {cfg['model']['fidelity']!r}; accepted: 'fe' (the study reads the "
                          f"housing accelerometers, which the lumped model does not give)")
    for folder in (args.out, *args.out.parents):  # checked before minutes of simulation, not at the first figure
        if folder.exists():
            if not folder.is_dir():
                raise ConfigError(f"--out: {args.out}: {folder} is a file; accepted: a folder (made if missing)")
            break
    command = "gearbox-sim condition-study" + ("" if args.out == Path("docs/condition_monitoring")
                                               else f" --out {args.out}") + (" --quick" if args.quick else "")
    if args.config is not None:
        command += f" --config {args.config}"
    command += "".join(f" --set {o}" for o in args.overrides)
    label = str(args.config) if args.config else STUDY_CONFIG_LABEL
    reproduce(args.out, cfg, quick=args.quick, command=command, config_label=label)
    return 0
