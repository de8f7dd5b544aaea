"""The compile of one native kernel library, as a detached process (``native.py``): standard library only.

    python native_build.py LOCK C_FILE LIBRARY ERROR_FILE -- COMPILER [ARGS ...]

Runs at the lowest priority, takes the lock (another process compiling the same library: nothing to do), runs
``COMPILER ARGS C_FILE -o TEMP`` and renames the complete library to ``LIBRARY`` (so a reader never sees half a
file); on failure it writes the compiler's message to ``ERROR_FILE`` (``native.py`` then keeps the SX functions
and does not try again for a day). Detached from the planning process, it finishes even when that ends first (a
CLI plan of half a second), and always removes its temporary files. The lock is released when it exits.
"""
from __future__ import annotations

import fcntl
import os
import subprocess
import sys

TIMEOUT_S = 300.0


def main(argv: list[str]) -> int:
    lock_path, c_file, library, error_file, sep, *command = argv
    if sep != "--" or not command:
        print(__doc__, file=sys.stderr)
        return 2
    try:
        os.nice(19)
    except OSError:
        pass
    temp = f"{library}.{os.getpid()}.tmp.so"
    try:
        with open(lock_path, "w") as lock:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                return 0  # another process compiles it
            if os.path.exists(library):
                return 0
            try:
                done = subprocess.run([*command, c_file, "-o", temp, "-lm"], capture_output=True, timeout=TIMEOUT_S)
                message = done.stderr.decode(errors="replace")
                ok = done.returncode == 0 and os.path.exists(temp)
            except (OSError, subprocess.TimeoutExpired) as exc:
                ok, message = False, f"{type(exc).__name__}: {exc}"
            if ok:
                os.replace(temp, library)
                return 0
            with open(error_file + ".tmp", "w") as err:
                err.write(message[-2000:] or "the compiler failed")
            os.replace(error_file + ".tmp", error_file)
            return 1
    finally:
        for f in (temp, c_file):
            try:
                os.unlink(f)
            except OSError:
                pass


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
