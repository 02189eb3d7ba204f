"""Process settings that keep the player's 1 kHz loop on time.

Measured with ``bench/bench_ticks.py`` (the loop traced from inside): the late ticks of
the setpoint loop are ticks whose ``time.sleep`` came back late while the thread was not
waiting for a CPU, i.e. it was waiting for the GIL, held by another thread of the player
(the action thread watching the move, the executor's threads). CPython hands the GIL
to a waiting thread only after the holder releases it or after the switch interval (5 ms
by default); with SCHED_FIFO the holder, an ordinary thread, can moreover be preempted by
any other process while the loop waits for it.

- :func:`tune_interpreter`: a short switch interval bounds that wait; the objects alive
  after start-up are moved out of the collector's sight (``gc.freeze``), so a collection
  triggered by another thread is short.
- :func:`realtime_process`: with ``realtime_priority``, every thread created afterwards
  (the executor's, the action thread) runs SCHED_FIFO at priority 1, below the loop,
  so a thread holding the GIL the loop needs is not preempted by ordinary processes; the
  process's memory is locked (``mlockall``) so no page of the loop is paged out.
"""

import ctypes
import gc
import os
import sys

#: GIL switch interval of the player [s] (CPython's default is 5 ms).
SWITCH_INTERVAL = 100e-6
#: SCHED_FIFO priority of the player's other threads when the loop has realtime_priority.
OTHERS_PRIORITY = 1
_MCL_CURRENT, _MCL_FUTURE, _MCL_ONFAULT = 1, 2, 4


def tune_interpreter():
    """Short GIL switch interval; freeze what start-up allocated out of the collector."""
    sys.setswitchinterval(SWITCH_INTERVAL)
    gc.collect()
    gc.freeze()


def realtime_process(priority, logger=None):
    """With ``priority`` > 0 (the loop's): SCHED_FIFO :data:`OTHERS_PRIORITY` for the
    calling thread and the threads it creates later; lock the process's memory. Returns
    an error text, or "" if granted (or not asked for)."""
    if priority <= 0:
        return ""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(OTHERS_PRIORITY))
    except (PermissionError, OSError) as err:
        return str(err)
    libc = ctypes.CDLL(None, use_errno=True)
    # ONFAULT: lock pages as they are touched, without committing every thread's stack
    if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE | _MCL_ONFAULT) != 0 and logger is not None:
        logger.warning(f"mlockall failed ({os.strerror(ctypes.get_errno())}); memory not locked")
    return ""
