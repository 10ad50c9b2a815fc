"""``make bench`` (part): the view never slows the cycle (issue 10).

``cobot3d run thesis-6.3 --io sim --telemetry …`` for ``BENCH_VIEW_SECONDS`` (default 30)
s at 1 kHz in wall time, alone, with ``cobot3d view --attach`` subscribed to its
telemetry (its default: SCHED_IDLE, ``--yield-cpu``), and with the viewer at normal
priority (``--no-yield-cpu``) — the viewer's server in its own process, posing the scene
from the 50 Hz stream; no browser (a browser rendering on this same 2-core machine is
outside the promise) —, alternated ``BENCH_VIEW_REPEATS`` (default 2) times: lateness median / p99 /
max and missed cycles, beside the runtime's targets (p99 ≤ 100 µs quiet). Then the
replay's start: ``cobot3d view --log`` of a 60-s log, from the command to the first
frame served (target < 2 s).
"""

from __future__ import annotations

import os
import re
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

from rich.console import Console
from rich.table import Table

SECONDS = float(os.environ.get("BENCH_VIEW_SECONDS", "30"))
#: the viewer beside the run: none, attached (its default: SCHED_IDLE), attached at
#: normal priority (what the default avoids)
_VARIANTS: dict[str, list[str] | None] = {
    "without": None,
    "with": [],
    "with, --no-yield-cpu": ["--no-yield-cpu"],
}
REPEATS = int(os.environ.get("BENCH_VIEW_REPEATS", "2"))


def _free_port(kind: socket.SocketKind) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _viewer(args: list[str], log: Path) -> tuple[subprocess.Popen[bytes], int]:
    """``cobot3d view ARGS`` on a free port; returns once it serves its page."""
    port = _free_port(socket.SOCK_STREAM)
    with log.open("wb") as f:
        proc = subprocess.Popen(
            [sys.executable, "-m", "cobot3d", "view", *args, "--port", str(port)],
            stderr=f,
            stdout=subprocess.DEVNULL,
        )
    t_end = time.monotonic() + 60.0
    while time.monotonic() < t_end:
        if proc.poll() is not None:
            raise RuntimeError(f"the viewer exited: {log.read_text()}")
        try:
            urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=0.5).close()
            return proc, port
        except OSError:
            time.sleep(0.05)
    proc.kill()
    raise RuntimeError(f"the viewer did not serve: {log.read_text()}")


def lateness_with_viewer(console: Console) -> None:
    from cobot3d.cli.run import run_robot
    from cobot3d.scenario import load_scenario

    sc = load_scenario("thesis-6.3", {"run.duration_s": SECONDS})
    table = Table(title=f"cobot3d run, {SECONDS:g} s at 1 kHz, with and without the viewer")
    for col in ("run", "viewer", "lateness median", "p99", "max", "missed"):
        table.add_column(col, justify="left" if col in ("run", "viewer") else "right")
    p99: dict[str, list[float]] = {k: [] for k in _VARIANTS}
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(REPEATS):
            for v, (key, extra) in enumerate(_VARIANTS.items()):
                port = _free_port(socket.SOCK_DGRAM)
                viewer = None
                if extra is not None:
                    viewer, _ = _viewer(
                        ["--attach", f"udp://127.0.0.1:{port}", "--scenario", "thesis-6.3", *extra],
                        Path(tmp) / "view.err",
                    )
                try:
                    out = run_robot(
                        sc,
                        "sim",
                        Path(tmp) / f"run{rep}-{v}.arrow",
                        SECONDS,
                        telemetry=f"udp://127.0.0.1:{port}",
                        quiet=True,
                    )
                finally:
                    if viewer is not None:
                        viewer.terminate()
                        viewer.wait(10)
                st = out.stats
                p99[key].append(st.lateness_p99_s)
                table.add_row(
                    str(rep + 1),
                    key,
                    f"{st.lateness_median_s * 1e6:.0f} µs",
                    f"{st.lateness_p99_s * 1e6:.0f} µs",
                    f"{st.lateness_max_s * 1e6:.0f} µs",
                    f"{st.missed} ({100 * st.missed / max(1, st.cycles + st.missed):.2f} %)"
                    + ("" if out.code == 0 else f" exit {out.code}: {out.reason}"),
                )
    console.print(table)
    med = {k: statistics.median(v) for k, v in p99.items()}
    wo = med["without"]
    console.print(
        "median p99 lateness: "
        + "; ".join(f"{k} {v * 1e6:.0f} µs ({v / wo:.1f}× without)" for k, v in med.items())
        + " — target p99 ≤ 100 µs quiet, with or without the viewer (its default)"
    )


def replay_start(console: Console) -> None:
    from cobot3d.record.stream import ArrowStreamRecorder
    from cobot3d.scenario import load_scenario
    from cobot3d.sim.runner import simulate

    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "r60.arrow"
        sc = load_scenario("thesis-6.3", {"run.duration_s": 60.0})
        simulate(sc.simulation, recorder=ArrowStreamRecorder(log), meta=sc.meta)
        starts = []
        for _ in range(3):
            t0 = time.perf_counter()
            proc, _port = _viewer(["--log", str(log)], Path(tmp) / "replay.err")
            wall = time.perf_counter() - t0
            t_end = time.monotonic() + 10.0  # its "ready in" line may follow the page
            while True:
                err = (Path(tmp) / "replay.err").read_text()
                m = re.search(r"ready in ([0-9.]+) s", err)
                if m or time.monotonic() > t_end:
                    break
                time.sleep(0.02)
            proc.terminate()
            proc.wait(10)
            starts.append((wall, float(m.group(1)) if m else float("nan")))
    table = Table(title="replay of a 60-s log: from the command to its page served")
    for col in ("wall median", "the viewer's own 'ready in'", "target"):
        table.add_column(col, justify="right")
    table.add_row(
        f"{statistics.median(s[0] for s in starts):.2f} s",
        f"{statistics.median(s[1] for s in starts):.2f} s",
        "< 2 s",
    )
    console.print(table)


def main() -> None:
    console = Console()
    t0 = time.perf_counter()
    lateness_with_viewer(console)
    replay_start(console)
    console.print(f"viewer benchmarks: {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
