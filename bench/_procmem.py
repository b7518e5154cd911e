"""Resident memory of this process from /proc (Linux), shared by the memory benchmarks."""


def status(field):
    """``VmRSS``, ``VmHWM``, ... of this process, in bytes."""
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(field + ":"):
                return int(line.split()[1]) * 1024
    raise RuntimeError(field)


def reset_peak():
    """Reset ``VmHWM`` to the current resident size (where the kernel allows it)."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    except OSError:
        pass
