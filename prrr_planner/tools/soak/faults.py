"""What the soak does to the controller: its hardware model (parameters) and stalls (SIGSTOP ... SIGCONT).

``--hardware`` chooses the controller's hardware model by its parameters (controller_node's ``hardware``,
``hardware_time_constant_ms``, ``state_interfaces``); ``--stall-every S`` stops the controller process with
SIGSTOP for 1.5-2.5 s at random times about every S s (uniform 0.5 S - 1.5 S apart, from a seeded numpy
Generator) and resumes it with SIGCONT: a controller that freezes, as a real one starved of CPU or paused
in a debugger does, while the planner keeps getting paths.
"""

from __future__ import annotations

import os
import signal
import threading
import time

HARDWARE = {
    "ideal": ("hardware:=ideal",),
    "lag": ("hardware:=lag", "hardware_time_constant_ms:=10.0"),
    "mock": ("hardware:=mock",),
    "position": ("state_interfaces:=[position]",),
}
STALL_S = (1.5, 2.5)          # how long one stall lasts, s (uniform)


def controller_parameters(hardware: str | None, extra=()) -> list[str]:
    """The controller's ``NAME:=VALUE`` parameters for a ``--hardware`` choice (None: its defaults) and ``extra``."""
    if hardware is not None and hardware not in HARDWARE:
        raise ValueError(f"--hardware must be one of {sorted(HARDWARE)}, not {hardware!r}")
    return [*(HARDWARE[hardware] if hardware else ()), *extra]


def stall_times(rng, every: float, n: int) -> list[tuple[float, float]]:
    """``n`` (wait before it, length) pairs of stalls, s: waits uniform in [0.5, 1.5] * ``every``."""
    return [(float(rng.uniform(0.5, 1.5) * every), float(rng.uniform(*STALL_S))) for _ in range(n)]


def stall_loop(soak, stop: threading.Event, every: float, rng) -> None:
    """SIGSTOP the controller now and then (see the module docstring) until ``stop``; always SIGCONT after."""
    while True:
        (wait, length), = stall_times(rng, every, 1)
        if stop.wait(wait):
            return
        proc, state = soak.controller, soak.controller_state
        if proc.poll() is not None:
            continue
        t_stop = time.monotonic()
        os.kill(proc.pid, signal.SIGSTOP)
        try:
            stop.wait(length)
        finally:
            os.kill(proc.pid, signal.SIGCONT)
        soak.stalls.append({"t_stop": t_stop, "t_cont": time.monotonic(), "state_at_stop": state,
                            "length_s": time.monotonic() - t_stop})


def kill_loop(soak, stop: threading.Event, every: float) -> None:
    """SIGKILL the controller mid-motion every ``every`` s, restart it and wait until it is matched."""
    while not stop.wait(every):
        deadline = time.monotonic() + 3.0           # mid-motion: wait (briefly) for it to execute
        while soak.controller_state != "executing" and time.monotonic() < deadline and not stop.is_set():
            time.sleep(0.01)
        old, state, t_kill = soak.controller, soak.controller_state, time.monotonic()
        soak.killed.add(old.pid)
        os.kill(old.pid, signal.SIGKILL)
        old.wait()
        with soak.lock:
            n_old = len(soak.js_arrival[-1])
            soak.js_arrival.append([])
            soak.js_stamp.append([])
        soak.controllers.append(soak.start_controller())
        up = soak.wait_for_nodes(timeout=60.0)
        t_up = time.monotonic()
        with soak.lock:
            first_js = soak.js_arrival[-1][0] if soak.js_arrival[-1] else None
        soak.kills.append({"pid": old.pid, "t_kill": t_kill, "state_at_kill": state, "up": up, "t_up": t_up,
                           "restart_s": t_up - t_kill, "joint_states_before": n_old,
                           "first_joint_state_s": None if first_js is None else first_js - t_kill})
        if not up:
            return
