"""``make bench`` (part): the 1 kHz runtime and the shared cycle, measured.

* the shared cycle's simulated seconds per wall second (thesis-6.3 with servos), side by
  side *in the same run* with the numpy-per-step reference loop (``sim_numpy.py``);
* ``cobot3d run`` for ``BENCH_RT_SECONDS`` (default 60) s at 1 kHz in wall time: lateness
  median / p99 / max and missed cycles, with the in-process plant and with the UDP plant
  process, quiet and with the other core busy, each without and with ``--realtime``; the
  UDP round trip;
* the log writer's sustained rows per second.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

SECONDS = float(os.environ.get("BENCH_RT_SECONDS", "60"))


def cycle_speed(console: Console) -> None:
    """The shared cycle vs the numpy-per-step loop in the build ``import cobot3d`` runs,
    each run and each loop in a fresh process (``run._time_runs``: what ran before in a
    process slows a run down), median of 5."""
    import cobot3d
    from run import _time_runs

    table = Table(
        title=f"the shared cycle ({cobot3d.BUILD}): simulated s per wall s (1 kHz control)"
    )
    for col in ("run", "cobot3d median", "numpy-per-step loop best", "ratio", "target"):
        table.add_column(col, justify="right" if col != "run" else "left")
    # the thesis's forms (what the thesis-* scenarios pin), then the default guidance
    # (safeguarded path parameter, field law, reachable set: docs/guidance.md)
    default = {
        "controller.path_parameter": "safeguarded",
        "controller.law": "field",
        "controller.direction": "follow",
    }
    runs = (
        ("thesis-5.4", "thesis-5.4", {}),
        ("thesis-6.3", "thesis-6.3", {}),
        ("thesis-6.3, safeguarded", "thesis-6.3", {"controller.path_parameter": "safeguarded"}),
        ("thesis-6.3, default guidance", "thesis-6.3", default),
    )
    src = Path(cobot3d.__file__).resolve().parents[1]
    got = _time_runs(
        src,
        5,
        pure=cobot3d.BUILD == "pure",
        runs=runs,
        numpy_reference=tuple(r[0] for r in runs),
    )
    for label, _, _ in runs:
        o, r = got["rt"][label], got["numpy"][label]
        table.add_row(label, f"{o:.0f}×", f"{r:.1f}×", f"{o / r:.1f}×", "≥ 10× the loop")
    console.print(table)


def _busy() -> subprocess.Popen[bytes]:
    code = f"import time\nt=time.time()+{SECONDS + 30}\nwhile time.time()<t: pass\n"
    return subprocess.Popen([sys.executable, "-c", code])


def _plant(realtime: bool = False) -> tuple[subprocess.Popen[bytes], int]:
    """A plant process; its stderr goes to a file (a pipe nobody drains would block it)."""
    import re

    err = Path(tempfile.mkstemp(suffix=".log")[1])
    cmd = [sys.executable, "-m", "cobot3d.cli", "plant", "--listen", "127.0.0.1:0"]
    with err.open("wb") as f:
        proc = subprocess.Popen(cmd + (["--realtime"] if realtime else []), stderr=f)
    for _ in range(200):
        m = re.search(r"udp://127\.0\.0\.1:(\d+)", err.read_text())
        if m:
            return proc, int(m.group(1))
        time.sleep(0.05)
    proc.kill()
    raise RuntimeError(f"the plant did not start: {err.read_text()}")


def loop_lateness(console: Console) -> None:
    """``cobot3d run`` at 1 kHz: lateness and missed cycles; the UDP round trip."""
    from cobot3d.cli.run import run_robot
    from cobot3d.scenario import load_scenario

    sc = load_scenario("thesis-6.3", {"run.duration_s": SECONDS})
    table = Table(title=f"cobot3d run, {SECONDS:g} s at 1 kHz (wall time)")
    for col in ("robot", "load", "lateness median", "p99", "max", "missed", "UDP RTT p99"):
        table.add_column(col, justify="right" if col not in ("robot", "load") else "left")
    targets = "targets: p99 ≤ 100 µs quiet; ≤ 0.5 % missed with a busy core; UDP RTT p99 ≤ 200 µs"
    # `--realtime` (both processes for UDP): SCHED_FIFO, mlockall, 1 µs timer slack where
    # permitted (the run's events say which were applied)
    for robot in ("sim", "udp", "sim --realtime", "udp --realtime"):
        rt = robot.endswith("--realtime")
        for load in ("quiet", "one core busy"):
            busy = _busy() if load != "quiet" else None
            plant = _plant(rt) if robot.startswith("udp") else None
            try:
                io = "sim" if plant is None else f"udp://127.0.0.1:{plant[1]}"
                with tempfile.TemporaryDirectory() as tmp:
                    out = run_robot(
                        sc, io, Path(tmp) / "run.arrow", SECONDS, quiet=True, realtime=rt
                    )
            finally:
                for p in (busy, plant[0] if plant else None):
                    if p is not None:
                        p.kill()
                        p.wait()
            st = out.stats
            rtt = "—" if out.link is None else f"{out.link.rtt_p99_s * 1e6:.0f} µs"
            table.add_row(
                robot,
                load,
                f"{st.lateness_median_s * 1e6:.0f} µs",
                f"{st.lateness_p99_s * 1e6:.0f} µs",
                f"{st.lateness_max_s * 1e6:.0f} µs",
                f"{st.missed} ({100 * st.missed / max(1, st.cycles + st.missed):.2f} %)"
                + ("" if out.code == 0 else f" exit {out.code}: {out.reason}"),
                rtt,
            )
    console.print(table)
    console.print(targets)


def writer_speed(console: Console) -> None:
    """Sustained rows per second of the streamed log."""
    from cobot3d.record.stream import bench_writer

    with tempfile.TemporaryDirectory() as tmp:
        rates = [bench_writer(200_000, Path(tmp) / f"w{i}.arrow") for i in range(3)]
    table = Table(title="log writer (Arrow IPC stream, 70 values a row)")
    for col in ("rows/s median", "target"):
        table.add_column(col, justify="right")
    table.add_row(f"{statistics.median(rates):,.0f}", "≥ 20,000 rows/s")
    console.print(table)


def main() -> None:
    """All runtime benchmarks."""
    console = Console()
    t0 = time.perf_counter()
    cycle_speed(console)
    writer_speed(console)
    loop_lateness(console)
    console.print(f"runtime benchmarks: {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
