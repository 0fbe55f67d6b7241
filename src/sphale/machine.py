"""What a run was measured on (recorded with its figures): the CPU."""
from __future__ import annotations

from pathlib import Path


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``; ``platform.processor()`` elsewhere)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform

    return platform.processor() or platform.machine()


def peak_rss_mb() -> float | None:
    """This process's peak resident memory [MB]: the kernel's high-water mark of its own memory
    (``VmHWM`` of /proc/self/status). Not ``ru_maxrss``: Linux carries the launching process's
    peak across fork and exec into it, so a run started from a large process (a test worker, a
    notebook) would report that one's. ``ru_maxrss`` where /proc is not there; None if neither."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return float(line.split()[1]) / 1024.0  # kB
    except OSError:
        pass
    try:
        import resource
        import sys

        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return float(peak) / (2.0**20 if sys.platform == "darwin" else 1024.0)
    except (ImportError, OSError):  # pragma: no cover (not on Linux)
        return None
