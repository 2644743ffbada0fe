"""Launcher for the python-can-remote hub with a bounded lifetime (run by path, not as a package module).

``python _hub_main.py PARENT_PID MAX_LIFETIME_S -- <python -m can_remote arguments>``: runs
``can_remote``'s command-line main and exits on its own when the parent process is gone or after
``MAX_LIFETIME_S`` seconds (0: no limit), so a crashed test run never leaves a hub behind.
"""
import os
import sys
import threading
import time


def _watchdog(parent_pid, max_lifetime_s):
    t_end = time.monotonic() + max_lifetime_s if max_lifetime_s > 0 else None
    while True:
        time.sleep(0.2)
        if os.getppid() != parent_pid or (t_end is not None and time.monotonic() > t_end):
            os._exit(3)


def main(argv):
    parent_pid = int(argv[0])
    max_lifetime_s = float(argv[1])
    rest = argv[argv.index("--") + 1:]
    threading.Thread(target=_watchdog, args=(parent_pid, max_lifetime_s), daemon=True).start()
    sys.argv = ["can_remote"] + rest
    from can_remote.__main__ import main as hub_main
    import gc
    gc.collect()
    gc.freeze()     # the imported modules leave the collector's scans (a full pass costs milliseconds)
    hub_main()


if __name__ == "__main__":
    main(sys.argv[1:])
