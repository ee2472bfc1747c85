"""CPU detection for thread counts: the cores other processes keep busy, and the count `threads = "auto"` picks."""

from __future__ import annotations

import math
import os
import time

#: `threads = "auto"` never picks more than this: two threads are the most measured to help the
#: PPO update (docs/learning.md, "Threads"); more are untested
AUTO_MAX_THREADS = 2
#: a core counts as free when at least this fraction of it was idle during the sample
FREE_CORE_IDLE = 0.75


def _cpu_times():
    """(total, idle) jiffies of all CPUs from /proc/stat; idle includes iowait, steal is busy."""
    with open("/proc/stat") as fh:
        values = [int(v) for v in fh.readline().split()[1:9]]
    return sum(values), values[3] + values[4]


def busy_cores(sample_seconds: float = 0.25) -> float:
    """Cores kept busy by other processes (machine-wide), measured now.

    On Linux: /proc/stat sampled over `sample_seconds` while this process sleeps, so only the
    others count. Elsewhere (or if unreadable): the 1-minute load average, which also counts
    this process's own recent work and lags a minute behind.
    """
    try:
        total0, idle0 = _cpu_times()
        time.sleep(sample_seconds)
        total1, idle1 = _cpu_times()
        if total1 > total0:
            return (os.cpu_count() or 1) * (1.0 - (idle1 - idle0) / (total1 - total0))
    except (OSError, ValueError, IndexError):
        pass
    try:
        return float(os.getloadavg()[0])
    except (AttributeError, OSError):
        return 0.0


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def auto_threads(busy: float | None = None, cores: int | None = None, online: int | None = None) -> int:
    """The torch thread count for `threads = "auto"`: the free cores, 1 to AUTO_MAX_THREADS.

    free = min(cores, online - busy) (cores: this process's usable cores; online: the
    machine's, `os.cpu_count()`; busy: `busy_cores()`), a core counting when at least
    FREE_CORE_IDLE of it is idle. One thread whenever the machine is
    busy: two OpenMP threads that share a core with another process spin and collapse (8k
    env-steps/s against 24k at one thread, docs/learning.md), while on free cores they gain
    about 1.6x in the update.
    """
    cores = usable_cores() if cores is None else int(cores)
    busy = busy_cores() if busy is None else float(busy)
    online = (os.cpu_count() or cores) if online is None else int(online)
    free = min(cores, online - busy)
    return max(1, min(AUTO_MAX_THREADS, math.floor(free + (1.0 - FREE_CORE_IDLE) + 1e-9)))  # free <= cores


def resolve_threads(threads) -> int:
    """A config's `threads` as a count: itself, or `auto_threads()` for "auto"."""
    return auto_threads() if threads == "auto" else int(threads)


__all__ = ["AUTO_MAX_THREADS", "FREE_CORE_IDLE", "auto_threads", "busy_cores", "resolve_threads", "usable_cores"]
