"""What the soak samples of the node processes and the machine: resident memory, CPU time, load (psutil)."""

from __future__ import annotations

import math

import psutil

MIB = 2 ** 20


class ProcessProbe:
    """Resident memory and CPU time of processes by pid; ``None`` for a process that is gone.

    Keeps one :class:`psutil.Process` per pid, so that a pid the system reuses for another process
    after ours ended is not mistaken for ours (psutil checks the creation time).
    """

    def __init__(self) -> None:
        self._procs: dict[int, psutil.Process | None] = {}

    def _process(self, pid: int) -> psutil.Process | None:
        if pid not in self._procs:
            try:
                self._procs[pid] = psutil.Process(pid)
            except psutil.Error:
                self._procs[pid] = None
        return self._procs[pid]

    def rss_mib(self, pid: int) -> float | None:
        """Resident set size [MiB] of ``pid``, or None if it has ended (a zombie counts as ended)."""
        proc = self._process(pid)
        try:
            return None if proc is None else proc.memory_info().rss / MIB
        except psutil.Error:
            return None

    def cpu_seconds(self, pid: int) -> float | None:
        """User + system CPU time [s] of ``pid`` itself (not of its children), or None if it has ended."""
        proc = self._process(pid)
        try:
            if proc is None:
                return None
            times = proc.cpu_times()
            return times.user + times.system
        except psutil.Error:
            return None


def load_average() -> float:
    """The machine's 1-minute load average (nan where the platform has none)."""
    try:
        return float(psutil.getloadavg()[0])
    except (OSError, AttributeError):
        return math.nan
