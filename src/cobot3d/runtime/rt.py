"""Real-time settings of the controller process (Linux): what each needs and costs.

:func:`apply_realtime` asks the kernel for

* **SCHED_FIFO** at a priority (``os.sched_setscheduler``): the loop preempts every
  normal task when its sleep ends. Needs root, ``CAP_SYS_NICE`` or an ``rtprio`` limit
  (``ulimit -r``). The kernel's RT throttling (``/proc/sys/kernel/sched_rt_runtime_us``,
  95 % by default) still leaves the other tasks some time if the loop never sleeps.
* **mlockall(MCL_CURRENT | MCL_FUTURE)** (libc through ctypes): no page fault on the
  control path. Needs ``CAP_IPC_LOCK`` or a ``memlock`` limit (``ulimit -l``) above the
  process's size.
* **timer slack** (``prctl(PR_SET_TIMERSLACK)`` through ctypes): how late the kernel may
  end a sleep to batch wake-ups (50 µs by default for a normal thread; SCHED_FIFO
  threads get none). Always permitted.
* **CPU affinity** (``os.sched_setaffinity``): keep the loop on chosen CPUs.

:func:`yield_cpu` is the other side: a tool that runs beside the loop on the same
machine (``cobot3d view --attach``) lowers itself to SCHED_IDLE, so its bursts of work
never delay the loop's wake-up (docs/viewer.md has the measurement).

Each setting that is refused gives a message that says why and how to permit it, instead
of an exception: the loop still runs, with worse timing, and the caller logs the
messages. The returned :class:`RealtimeReport` is a ``list[str]`` of these messages with
:meth:`~RealtimeReport.restore`, which puts back what can be put back (scheduler,
affinity, timer slack; memory is unlocked). On other systems every message says the
setting is unavailable.
"""

from __future__ import annotations

import ctypes
import errno
import os
import sys
from dataclasses import dataclass
from types import TracebackType

__all__ = [
    "RealtimeReport",
    "RealtimeSettings",
    "apply_realtime",
    "yield_cpu",
]

_MCL_CURRENT = 1
_MCL_FUTURE = 2
_PR_SET_TIMERSLACK = 29
_PR_GET_TIMERSLACK = 30


def _is_linux() -> bool:
    return sys.platform.startswith("linux")


def _libc() -> ctypes.CDLL:
    # dlopen(NULL): the running program with the C library it links (glibc, musl)
    return ctypes.CDLL(None, use_errno=True)


def _errname(code: int) -> str:
    return errno.errorcode.get(code, str(code))


def _policy_name(policy: int) -> str:
    for name in ("SCHED_OTHER", "SCHED_BATCH", "SCHED_IDLE", "SCHED_FIFO", "SCHED_RR"):
        if getattr(os, name, None) == policy:
            return name
    return f"policy {policy}"


@dataclass(frozen=True, slots=True)
class RealtimeSettings:
    """What :func:`apply_realtime` should ask for (None / False: leave as it is).

    ``priority``: SCHED_FIFO priority 1…99; ``lock_memory``: mlockall; ``timer_slack_ns``:
    the thread's timer slack (≥ 1 ns); ``cpus``: the CPUs the process may run on.
    """

    priority: int | None = None
    lock_memory: bool = False
    timer_slack_ns: int | None = None
    cpus: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        p = self.priority
        if p is not None and not (isinstance(p, int) and not isinstance(p, bool) and 1 <= p <= 99):
            raise ValueError(f"priority = {p!r}: must be an integer in [1, 99] (SCHED_FIFO)")
        s = self.timer_slack_ns
        if s is not None and not (isinstance(s, int) and not isinstance(s, bool) and s >= 1):
            raise ValueError(f"timer_slack_ns = {s!r}: must be an integer >= 1 ns")
        c = self.cpus
        if c is not None and not (
            len(c) > 0 and all(isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in c)
        ):
            raise ValueError(f"cpus = {c!r}: must be a non-empty tuple of CPU numbers >= 0")

    def apply(self) -> RealtimeReport:
        """:func:`apply_realtime` with these settings."""
        return apply_realtime(self.priority, self.lock_memory, self.timer_slack_ns, self.cpus)


class RealtimeReport(list[str]):
    """The messages of :func:`apply_realtime`, one per setting asked for, in order.

    ``ok`` is True when every setting was applied. :meth:`restore` undoes what was
    applied (use it, or ``with apply_realtime(...) as report:``, at the end of a run).
    """

    def __init__(self) -> None:
        super().__init__()
        self.ok = True
        self._scheduler: tuple[int, int] | None = None
        self._affinity: set[int] | None = None
        self._slack_ns: int | None = None
        self._locked = False

    def _say(self, message: str, ok: bool) -> None:
        self.append(message)
        self.ok = self.ok and ok

    def restore(self) -> list[str]:
        """Put back the scheduler, affinity and timer slack; unlock memory. Idempotent.

        Returns one message per setting restored (or that could not be).
        """
        out: list[str] = []
        if self._scheduler is not None:
            policy, prio = self._scheduler
            try:
                os.sched_setscheduler(0, policy, os.sched_param(prio))
                out.append(f"scheduler restored to {_policy_name(policy)} priority {prio}")
            except OSError as e:
                out.append(f"scheduler not restored: {_errname(e.errno or 0)} ({e.strerror})")
            self._scheduler = None
        if self._affinity is not None:
            try:
                os.sched_setaffinity(0, self._affinity)
                out.append(f"CPU affinity restored to {sorted(self._affinity)}")
            except OSError as e:
                out.append(f"CPU affinity not restored: {_errname(e.errno or 0)} ({e.strerror})")
            self._affinity = None
        if self._slack_ns is not None:
            if _libc().prctl(_PR_SET_TIMERSLACK, ctypes.c_ulong(self._slack_ns), 0, 0, 0) == 0:
                out.append(f"timer slack restored to {self._slack_ns} ns")
            else:
                out.append(f"timer slack not restored: {_errname(ctypes.get_errno())}")
            self._slack_ns = None
        if self._locked:
            if _libc().munlockall() == 0:
                out.append("memory unlocked (munlockall)")
            else:
                out.append(f"memory not unlocked: {_errname(ctypes.get_errno())}")
            self._locked = False
        return out

    def __enter__(self) -> RealtimeReport:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.restore()


def _apply_fifo(report: RealtimeReport, priority: int) -> None:
    what = f"SCHED_FIFO priority {priority}"
    try:
        before = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        import resource  # Unix only

        soft, _ = resource.getrlimit(resource.RLIMIT_RTPRIO)
        report._say(
            f"{what}: not permitted (EPERM) — run as root, grant CAP_SYS_NICE "
            f"(setcap cap_sys_nice+ep) or raise the rtprio limit (ulimit -r is {soft}); "
            "running with the normal scheduler",
            False,
        )
        return
    except OSError as e:
        report._say(f"{what}: failed ({_errname(e.errno or 0)}: {e.strerror})", False)
        return
    if report._scheduler is None:
        report._scheduler = before
    report._say(f"{what}: applied (was {_policy_name(before[0])})", True)


def _apply_mlock(report: RealtimeReport) -> None:
    what = "mlockall(MCL_CURRENT | MCL_FUTURE)"
    if _libc().mlockall(_MCL_CURRENT | _MCL_FUTURE) == 0:
        report._locked = True
        report._say(f"{what}: applied", True)
        return
    code = ctypes.get_errno()
    if code in (errno.EPERM, errno.ENOMEM):
        import resource  # Unix only

        soft, _ = resource.getrlimit(resource.RLIMIT_MEMLOCK)
        limit = "unlimited" if soft == resource.RLIM_INFINITY else f"{soft // 1024} kB"
        report._say(
            f"{what}: not permitted ({_errname(code)}) — needs CAP_IPC_LOCK or a memlock "
            f"limit above the process size (ulimit -l is {limit}); memory may page",
            False,
        )
    else:
        report._say(f"{what}: failed ({_errname(code)})", False)


def _apply_slack(report: RealtimeReport, slack_ns: int) -> None:
    what = f"timer slack {slack_ns} ns"
    libc = _libc()
    before = int(libc.prctl(_PR_GET_TIMERSLACK, 0, 0, 0, 0))
    if libc.prctl(_PR_SET_TIMERSLACK, ctypes.c_ulong(slack_ns), 0, 0, 0) != 0:
        code = ctypes.get_errno()
        word = "not permitted" if code == errno.EPERM else "failed"
        report._say(f"{what}: {word} ({_errname(code)})", False)
        return
    if report._slack_ns is None and before > 0:
        report._slack_ns = before
    report._say(f"{what}: applied (was {before} ns)", True)


def _apply_affinity(report: RealtimeReport, cpus: tuple[int, ...]) -> None:
    what = f"CPU affinity {sorted(set(cpus))}"
    try:
        before = os.sched_getaffinity(0)
        os.sched_setaffinity(0, cpus)
    except PermissionError:
        report._say(f"{what}: not permitted (EPERM)", False)
        return
    except OSError as e:
        hint = f" — this machine has CPUs 0…{(os.cpu_count() or 1) - 1}"
        report._say(f"{what}: failed ({_errname(e.errno or 0)}: {e.strerror}){hint}", False)
        return
    if report._affinity is None:
        report._affinity = before
    report._say(f"{what}: applied", True)


def apply_realtime(
    priority: int | None = None,
    lock_memory: bool = False,
    timer_slack_ns: int | None = None,
    cpus: tuple[int, ...] | None = None,
) -> RealtimeReport:
    """Apply the real-time settings asked for; one message per setting (see module doc).

    Never raises for a refused setting (the message says why and how to permit it);
    raises ``ValueError`` for a value out of range. Call ``restore()`` on the result to
    undo, or use it as a context manager.
    """
    RealtimeSettings(priority, lock_memory, timer_slack_ns, cpus)  # validates
    report = RealtimeReport()
    asked = [
        (cpus is not None, "CPU affinity"),
        (timer_slack_ns is not None, "timer slack"),
        (lock_memory, "mlockall"),
        (priority is not None, "SCHED_FIFO"),
    ]
    if not _is_linux():
        for wanted, name in asked:
            if wanted:
                report._say(f"{name}: unavailable on {sys.platform} (Linux only)", False)
        return report
    # affinity first (the scheduler change then applies on the chosen CPUs), FIFO last
    if cpus is not None:
        _apply_affinity(report, cpus)
    if timer_slack_ns is not None:
        _apply_slack(report, timer_slack_ns)
    if lock_memory:
        _apply_mlock(report)
    if priority is not None:
        _apply_fifo(report, priority)
    return report


def yield_cpu() -> str:
    """Lower this thread — and the threads it starts afterwards, which inherit it — to
    the lowest CPU priority: SCHED_IDLE on Linux (it runs only when no normal task wants
    the CPU), else ``nice`` 19. Lowering one's own priority needs no privilege. Returns
    what was applied, or why nothing was (never raises)."""
    if _is_linux() and hasattr(os, "SCHED_IDLE"):
        try:
            os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
        except OSError as e:
            return f"SCHED_IDLE: failed ({_errname(e.errno or 0)}: {e.strerror})"
        return "SCHED_IDLE"
    try:
        os.nice(19 - os.nice(0))
    except (OSError, AttributeError) as e:
        return f"nice 19: failed ({e})"
    return "nice 19"
