"""SCHED_FIFO in tests: whether this machine lets a thread have it, what a process's have."""

import os
import pathlib
import threading
from typing import Dict, Tuple

#: Field 41 of /proc/PID/task/TID/stat: the scheduling policy (1 = SCHED_FIFO).
SCHED_FIFO_POLICY = 1


def fifo_permitted() -> bool:
    """Return whether this process may give a thread SCHED_FIFO (CAP_SYS_NICE)."""
    allowed = []

    def probe() -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
            allowed.append(True)
        except (AttributeError, OSError):
            allowed.append(False)
    thread = threading.Thread(target=probe)
    thread.start()
    thread.join()
    return allowed[0]


def thread_policies(pid: int) -> Dict[int, Tuple[int, int]]:
    """Return {thread id: (policy, real-time priority)} of process ``pid`` from /proc."""
    policies = {}
    for task in pathlib.Path(f'/proc/{pid}/task').iterdir():
        try:
            stat = (task / 'stat').read_text()
        except OSError:
            continue                      # the thread ended meanwhile
        fields = stat[stat.rindex(')') + 2:].split()   # after "pid (comm)"
        policies[int(task.name)] = (int(fields[38]), int(fields[37]))
    return policies
