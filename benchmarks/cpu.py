"""CPU seconds spent by processes, from Linux /proc, for the benchmarks' per-request figures.

On a shared two-core machine wall-clock rates move with whatever else runs; CPU seconds per
request, split between the server, PostgreSQL, the workers and the client, move much less
and show where the time goes.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

_TICK = os.sysconf("SC_CLK_TCK")


def _stat_fields(stat: Path) -> tuple[str, list[str]] | None:
    """(command name, the fields after it) of one /proc/PID/stat, or None if it is gone."""
    try:
        text = stat.read_text()
    except OSError:  # the process exited
        return None
    head, _, rest = text.rpartition(")")
    return head.partition("(")[2], rest.split()


def _cpu(fields: list[str]) -> float:
    # fields[0] is field 3 (state); utime and stime are fields 14 and 15
    return (int(fields[11]) + int(fields[12])) / _TICK


def _sum_over(keep: Callable[[str, list[str]], bool]) -> float:
    total = 0.0
    for stat in Path("/proc").glob("[0-9]*/stat"):
        parsed = _stat_fields(stat)
        if parsed is not None and keep(*parsed):
            total += _cpu(parsed[1])
    return total


def process_cpu_s(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` so far."""
    parsed = _stat_fields(Path(f"/proc/{pid}/stat"))
    return 0.0 if parsed is None else _cpu(parsed[1])


def group_cpu_s(pgid: int) -> float:
    """CPU seconds of the live processes of process group ``pgid`` (a server started with
    ``start_new_session=True`` and the children it forked)."""
    return _sum_over(lambda _name, fields: int(fields[2]) == pgid)


def postgres_cpu_s() -> float:
    """CPU seconds of every running PostgreSQL process on this host."""
    return _sum_over(lambda name, _fields: name == "postgres")
