"""What the verbs share: the model-config arguments, the checks of option values, the printing, the exit codes."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from ..model.config import ConfigError, load_config
from .broken_pipe import stdout_is_broken


def add_config_args(p: argparse.ArgumentParser, default_config: str = "msg_configs/paper.yaml") -> None:
    p.add_argument("--config", type=Path, default=None, help=f"model config YAML (default: {default_config})")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override one parameter, e.g. --set mesh.half_backlash=4e-6 (repeatable)")


def add_node_target_args(p: argparse.ArgumentParser) -> None:
    """The topic map and namespace of the node a verb talks to (``--topics``, ``--namespace``)."""
    p.add_argument("--topics", type=Path, default=None, help="topic map (default: msg_configs/topics.yaml)")
    p.add_argument("--namespace", default="/", help="the node's namespace, e.g. /gb1 (default: the root)")


def add_monitor_args(p: argparse.ArgumentParser) -> None:
    """What the condition indicators are computed from (``gearbox-sim monitor``, ``gearbox-analyze condition``)."""
    from ..analysis import condition as cm

    p.add_argument("--channel", default=cm.DEFAULT_CHANNEL, choices=cm.ACCELEROMETER_CHANNELS,
                   help=f"the housing accelerometer (default {cm.DEFAULT_CHANNEL}: nearest the mesh, pinion side)")
    p.add_argument("--points-per-rev", default=None, metavar="PINION,WHEEL",
                   help=f"order-resampled points per revolution of each shaft (default "
                        f"{cm.DEFAULT_POINTS_PER_REV['pinion']},{cm.DEFAULT_POINTS_PER_REV['wheel']})")
    p.add_argument("--tsa-revolutions", type=int, default=cm.DEFAULT_TSA_REVOLUTIONS,
                   help=f"revolutions in the time-synchronous average (default {cm.DEFAULT_TSA_REVOLUTIONS})")
    p.add_argument("--baseline-revolutions", type=int, default=cm.DEFAULT_BASELINE_REVOLUTIONS,
                   help=f"the first indicator revolutions of each shaft that make the healthy baseline (default "
                        f"{cm.DEFAULT_BASELINE_REVOLUTIONS})")


def monitor_settings(args, teeth: tuple[int, int]):
    """The checked :class:`~gearbox_sim_node.analysis.condition.MonitorSettings` of :func:`add_monitor_args`."""
    from ..analysis import condition as cm

    points = (cm.DEFAULT_POINTS_PER_REV["pinion"], cm.DEFAULT_POINTS_PER_REV["wheel"])
    if args.points_per_rev is not None:
        try:
            points = tuple(int(v) for v in args.points_per_rev.split(","))
        except ValueError:
            points = ()
        if len(points) != 2:
            raise ConfigError(f"--points-per-rev: got {args.points_per_rev!r}; accepted: two ints PINION,WHEEL")
    return cm.MonitorSettings(channel=args.channel, points_per_rev=points, tsa_revolutions=args.tsa_revolutions,
                              baseline_revolutions=args.baseline_revolutions).check(teeth)


def check_node_target(args) -> None:
    from ..record.topics import check_namespace

    check_namespace("--namespace", args.namespace)


def config(args) -> dict:
    return load_config(args.config, args.overrides)


def positive(option: str, value: float, unit: str) -> None:
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(f"{option}: got {value!r}; accepted: > 0 {unit}")


def new_file(option: str, path: Path) -> None:
    if path.exists():
        raise ConfigError(f"{option}: {path} exists; accepted: a new file")


def print_table(d: dict, indent: str = "") -> None:
    for k, v in d.items():
        if isinstance(v, dict):
            print(f"{indent}{k}:")
            print_table(v, indent + "  ")
        elif isinstance(v, float):
            print(f"{indent}{k}: {v:.6g}")
        elif isinstance(v, list):
            print(f"{indent}{k}: " + ", ".join(f"{x:.6g}" if isinstance(x, float) else str(x) for x in v))
        else:
            print(f"{indent}{k}: {v}")


def json_ready(value):
    """``value`` with every NaN and infinity (undefined values) as None, recursively through dicts, lists and
    tuples; numpy scalars and arrays become Python numbers and lists."""
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):  # numpy scalar or array
        return json_ready(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def json_text(value, indent: int | None = 2) -> str:
    """Strict JSON (RFC 8259) of ``value``: undefined numbers as null, never NaN or Infinity."""
    return json.dumps(json_ready(value), indent=indent, allow_nan=False)


def print_json(value) -> None:
    print(json_text(value))


def print_result(d, as_json: bool) -> None:
    if as_json:
        print_json(d)
    else:
        print_table(d)


def _error(exc: BaseException, code: int) -> int:
    print(f"gearbox-sim: error: {exc}", file=sys.stderr)
    return code


def invoke(verb, args) -> int:
    """Run a verb. Bad input (a bad value, a damaged file) exits 2 with one line on stderr; a run that fails exits
    1. The verbs that talk to ROS 2 treat every ValueError as bad input (a bad file or value), the others hold BLAS
    to one thread."""
    if getattr(verb, "uses_ros", lambda _: False)(args):
        from ..record import BagError

        try:
            return verb.run(args)
        except (BagError, ConfigError, ValueError) as exc:
            return _error(exc, 2)
    from ..blas import one_blas_thread

    from ..record import BagCorruptError, BagError

    with one_blas_thread():
        try:
            return verb.run(args)
        except (ConfigError, BagCorruptError) as exc:  # bad input: a bad value or a damaged file
            return _error(exc, 2)
        except BrokenPipeError as exc:
            if stdout_is_broken():
                raise  # the reader of our output has gone: main ends quietly (broken_pipe.py)
            return _error(exc, 1)
        except (ValueError, RuntimeError, BagError, OSError) as exc:  # a failed run or a failed write
            return _error(exc, 1)
