"""A fake RobotIO for the robot-link tests, and a plant process built on it.

``FakeIO`` records its calls and advances a counter per ``write`` (the in-process RobotIO
contract: one write = one control period). ``python -c "import udp_fake; udp_fake.main()"``
(with this folder on ``sys.path``) runs a :class:`PlantServer` with it as a second process:
it prints its port, serves one session, then prints its statistics as JSON.
"""

from __future__ import annotations

import json
import math
import sys
from typing import Any

from cobot3d.errors import ConfigError
from cobot3d.hw.base import SampleStatus
from cobot3d.types import RawSample, SafeState, SteeringCommand

ZERO = SteeringCommand((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
HOME_OFFSETS = (11, -22, 33)


class FakeIO:
    """A RobotIO that clips steering to ±limit, holds in a safe state, counts periods
    (config: ``limit`` rad; ``explode_at``: the write number that raises)."""

    def __init__(self, config: dict[str, Any]) -> None:
        self.config = config
        self.limit = float(config.get("limit", 1.0))
        self.calls: list[str] = []
        self.safe_calls: list[SafeState] = []
        self.written: list[SteeringCommand] = []
        self.count = 0
        self.safe = SafeState.NONE
        self.applied = ZERO
        self.homed = False
        self.closed = False

    def configure(self) -> None:
        self.calls.append("configure")

    def activate(self) -> None:
        self.calls.append("activate")

    def home(self) -> tuple[int, int, int]:
        self.calls.append("home")
        self.homed = True
        return HOME_OFFSETS

    def read(self) -> RawSample:
        c = self.count
        counts = tuple(round(1000 * a) for a in self.applied.steering)
        return RawSample(
            t=1e-3 * c,
            seq=c,
            joint_counts=(c, -c, 2 * c),
            steering_counts=(counts[0], counts[1], counts[2]),
            force_L2=(0.5 * c, 0.0, -1.0),
            status=0 if self.homed else int(SampleStatus.NOT_HOMED),
        )

    def write(self, command: SteeringCommand) -> SteeringCommand:
        self.count += 1
        if self.count == self.config.get("explode_at"):
            raise RuntimeError("steering drive 2 over-current")
        self.written.append(command)
        values = (*command.steering, *command.rates)
        if self.safe == SafeState.NONE and all(math.isfinite(v) for v in values):
            lim = self.limit
            s = tuple(min(lim, max(-lim, a)) for a in command.steering)
            self.applied = SteeringCommand((s[0], s[1], s[2]), command.rates)
        return self.applied

    def safe_state(self, kind: SafeState) -> None:
        self.calls.append("safe_state")
        self.safe_calls.append(kind)
        self.safe = kind

    def rearm(self) -> None:
        self.calls.append("rearm")
        self.safe = SafeState.NONE

    def deactivate(self) -> None:
        self.calls.append("deactivate")

    def close(self) -> None:
        self.calls.append("close")
        self.closed = True


class FakeFactory:
    """``make_io``: builds FakeIOs (kept in ``created``). A config key ``"error"`` raises
    ConfigError with that message; ``"crash"`` raises RuntimeError."""

    def __init__(self) -> None:
        self.created: list[FakeIO] = []

    def __call__(self, config: dict[str, Any]) -> FakeIO:
        if "error" in config:
            raise ConfigError(str(config["error"]), key="robot")
        if "crash" in config:
            raise RuntimeError(str(config["crash"]))
        io = FakeIO(config)
        self.created.append(io)
        return io


def main() -> None:
    """The plant process: print the port, serve one session (≤ 10 s), print stats."""
    from cobot3d.hw.server import PlantServer

    server = PlantServer(("127.0.0.1", 0), make_io=FakeFactory(), command_timeout_s=1.0)
    _host, port = server.open()
    print(port, flush=True)
    stats = server.serve(max_seconds=10.0, max_sessions=1)
    out = {"sessions": stats.sessions, "commands": stats.commands, "dropped": stats.dropped}
    print(json.dumps(out), flush=True)


if __name__ == "__main__":
    sys.exit(main())
