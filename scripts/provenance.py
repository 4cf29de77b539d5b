"""The result files of the Python scripts, in the layout the mrflow binaries write: the
command, the commit (`MRFLOW_COMMIT`, else `git describe` of the working directory), the
time, the machine and the figures under `data`, written atomically."""

import json
import os
import platform
import subprocess
import sys
import time


def commit():
    env = os.environ.get("MRFLOW_COMMIT", "").strip()
    if env:
        return env
    try:
        return subprocess.check_output(
            ["git", "describe", "--always", "--dirty", "--abbrev=12"], text=True
        ).strip()
    except Exception:
        return "unknown"


def cpu():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def write_results(path, data, **versions):
    """Writes `data` with its provenance to `path`; `versions` (e.g. numpy=...) join the
    machine description."""
    out = {
        "command": " ".join([sys.executable] + sys.argv),
        "commit": commit(),
        "written": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "machine": {"cpu": cpu(), "threads": os.cpu_count(), "os": platform.platform(),
                    "python": platform.python_version(), **versions},
        "data": data,
    }
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(out, f, indent=2)
    os.replace(tmp, path)
