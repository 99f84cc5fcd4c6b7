"""A short description of the machine a benchmark ran on."""
import os
import platform
import time


def describe():
    cpu = platform.processor() or "unknown CPU"
    try:
        with open("/proc/cpuinfo") as handle:
            cpu = next(line.split(":", 1)[1].strip() for line in handle if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    memory = ""
    try:
        with open("/proc/meminfo") as handle:
            kib = int(next(line.split()[1] for line in handle if line.startswith("MemTotal")))
        memory = f", {kib / 2 ** 20:.0f} GiB"
    except (OSError, StopIteration, ValueError):
        pass
    return (f"{time.strftime('%Y-%m-%d %H:%M %Z')}: {cpu}, {os.cpu_count()} cores{memory}; "
            f"{platform.system()} {platform.release()}, Python {platform.python_version()}")
