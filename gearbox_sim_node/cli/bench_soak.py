"""``gearbox-sim bench --soak MINUTES``: the node's memory over a long recording.

The node runs as it would in a long job: its own process (``gearbox-sim-node``), ``real_time_factor`` 0,
``record_idle`` on, zstd chunks, the recording split at ``max_bag_size_mb``, and a subscriber to every topic in
another process (``gearbox-sim listen --count-only``), as in the measurement of issue 17. Every
:data:`SAMPLE_PERIOD_S` the node's resident set size is read from ``/proc/PID/status``. The figures: the RSS at
the baseline (minute 2, where the node has warmed up; a third of the run for runs shorter than 3 minutes), at
the end, the growth between the two, and the least-squares slope after the baseline (MB/min).

Each MCAP chunk the writer ends adds one chunk index (about 0.8 kB with this topic map) that the writer keeps
in memory until the file's summary is written at close; at ``real_time_factor`` 0 that is tens of chunks per
second. Splitting the recording bounds it to one part's chunks; with ``max_bag_size_mb`` 0 it grows for as long
as the file is open. Finished parts are deleted as the run goes (the disk would otherwise fill at several MB/s),
unless ``keep_files``.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

SAMPLE_PERIOD_S = 10.0
BASELINE_S = 120.0


def rss_mb(pid: int) -> float:
    """Resident set size of process ``pid``, MB (10^6 bytes), from /proc (Linux)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024 / 1e6
    raise RuntimeError(f"process {pid}: no VmRSS in /proc/{pid}/status")


def soak(minutes: float, max_bag_size_mb: float, log=print, keep_files: bool = False,
         sample_period_s: float = SAMPLE_PERIOD_S) -> dict:
    """Run the node ``minutes`` wall minutes as described in the module; the samples and the figures."""
    duration = 60.0 * float(minutes)
    baseline_s = BASELINE_S if duration >= 3 * BASELINE_S / 2 else duration / 3
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    with tempfile.TemporaryDirectory(prefix="gearbox_soak_") as tmp:
        bag_dir = Path(tmp) / "bags"
        log_path = Path(tmp) / "node.log"
        params = {"real_time_factor": 0.0, "record_idle": "true", "compression": "zstd", "bag_dir": str(bag_dir),
                  "max_bag_size_mb": float(max_bag_size_mb)}
        args = [sys.executable, "-m", "gearbox_sim_node.ros.start", "--ros-args"]
        for k, v in params.items():
            args += ["-p", f"{k}:={v}"]
        with open(log_path, "w") as node_log:
            node = subprocess.Popen(args, stdout=node_log, stderr=subprocess.STDOUT, env=env)
            listener = subprocess.Popen([sys.executable, "-m", "gearbox_sim_node.cli", "listen", "--duration",
                                         f"{duration + 120.0:.0f}", "--count-only"], stdout=subprocess.DEVNULL,
                                        stderr=subprocess.DEVNULL, env=env)
            samples: list[tuple[float, float]] = []
            sizes: dict[str, int] = {}  # each file seen and its last size (finished parts are deleted)
            try:
                t0 = time.monotonic()
                while True:
                    elapsed = time.monotonic() - t0
                    if node.poll() is not None:
                        raise RuntimeError(f"the node exited with code {node.returncode} after {elapsed:.0f} s: "
                                           f"{_tail(log_path)}")
                    samples.append((elapsed, rss_mb(node.pid)))
                    _note_files(bag_dir, sizes, keep_files)
                    if log:
                        log(f"{elapsed / 60:6.2f} min: node RSS {samples[-1][1]:7.1f} MB, {len(sizes)} file(s) so far")
                    if elapsed >= duration:
                        break
                    time.sleep(max(0.0, min(sample_period_s * len(samples), duration) - (time.monotonic() - t0)))
            finally:
                if node.poll() is None:
                    node.send_signal(signal.SIGINT)
                    try:
                        node.wait(60)
                    except subprocess.TimeoutExpired:
                        node.kill()
                        node.wait(10)
                listener.terminate()
                listener.wait(10)
            _note_files(bag_dir, sizes, keep_files=True)
    t = np.array([s[0] for s in samples])
    rss = np.array([s[1] for s in samples])
    base = int(np.argmin(np.abs(t - baseline_s)))
    after = t >= t[base]
    slope = float(np.polyfit(t[after] / 60.0, rss[after], 1)[0]) if np.count_nonzero(after) >= 2 else 0.0
    return {"minutes": float(minutes), "max_bag_size_mb": float(max_bag_size_mb), "baseline_s": float(t[base]),
            "rss_mb_at_baseline": float(rss[base]), "rss_mb_end": float(rss[-1]),
            "growth_mb": float(rss[-1] - rss[base]), "slope_mb_per_min": slope, "rss_mb_max": float(rss.max()),
            "files_written": len(sizes), "bytes_written": sum(sizes.values()), "node_exit_code": node.returncode,
            "samples": [[round(a, 1), round(b, 2)] for a, b in samples]}


def _part_number(path: Path) -> int:
    """N of ``<stem>_partN.mcap``, 1 for the first part ``<stem>.mcap``."""
    head, sep, tail = path.stem.rpartition("_part")
    return int(tail) if sep and head and tail.isdigit() else 1


def _note_files(bag_dir: Path, sizes: dict[str, int], keep_files: bool) -> None:
    """Note each file in ``bag_dir`` and its size; unless ``keep_files``, delete all but the last part (the open
    one), the others' sizes then final. The last part by its number, not by the time of the last write: the node
    opens the next part before it closes the previous one, whose footer is then written later."""
    files = sorted(bag_dir.glob("*.mcap"), key=lambda p: (_part_number(p), p.stat().st_mtime_ns)) \
        if bag_dir.is_dir() else []
    for p in files:
        sizes[p.name] = p.stat().st_size
    if not keep_files:
        for p in files[:-1]:
            p.unlink()


def _tail(path: Path, lines: int = 5) -> str:
    return " | ".join(path.read_text(errors="replace").strip().splitlines()[-lines:])
