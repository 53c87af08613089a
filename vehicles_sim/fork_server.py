"""`python -m vehicles_sim.fork_server FLEET-ARGS`: forks the vehicle processes of one run.

Importing torch and building the model take seconds of CPU and some 200 MB per process;
64 vehicle processes that each did it on 2 cores missed a 60 s ready timeout. This process
does it once (`vehicles_sim.node.preload`), freezes the heap out of the garbage collector's
reach, and forks every vehicle from there: they share the interpreter, torch and the
model's weights copy-on-write. It opens no zenoh session and starts no thread (checked
before each fork), since a forked child inherits no thread but every lock they held.

It talks to `swarmctl.flight.processes` in lines. On stdin: `spawn I`, `send I HOST:PORT ...`
(forwarded to vehicle I's control pipe: where it sends MAVLink), `signal I SIGNUM`. On
stdout (a pipe only this protocol writes; stray prints go to stderr): `up`, `spawned I
PID`, `ready I HOST:PORT` (written by the vehicle itself), `exited I CODE` (negative: the
signal), `failed I WHY` (not forked). End of stdin stops it: SIGTERM to every vehicle,
SIGKILL after a grace period. It dies with its parent, and its vehicles die with it (the
kernel's parent-death signal).
"""

from __future__ import annotations

import contextlib
import gc
import os
import select
import signal
import sys
import time
import traceback

from vehicles_sim.node import STOP_SIGNALS, Preloaded, preload, serve

GRACE_S = 5.0
POLL_S = 0.1
SERVER_NAME = "vehicle forks"
"""Its /proc/PID/comm; each vehicle it forks is `vehicle I`."""
PR_SET_PDEATHSIG = 1
PR_SET_NAME = 15


def _prctl(option: int, arg: int | bytes) -> None:
    import ctypes

    ctypes.CDLL(None, use_errno=True).prctl(option, arg, 0, 0, 0)


def die_with_parent() -> None:
    """SIGTERM this process when its parent dies (even by SIGKILL); exit now if the parent
    is already gone (it may have died before the request)."""
    parent = os.getppid()
    _prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    if os.getppid() != parent:
        os._exit(0)


def name_process(name: str) -> None:
    """What `ps -o comm` and /proc/PID/comm show (15 bytes at most)."""
    _prctl(PR_SET_NAME, name.encode()[:15])


def _threads() -> int:
    return len(os.listdir("/proc/self/task"))


class ForkServer:
    """The server's state: one forked process and one control pipe per live vehicle."""

    def __init__(self, pre: Preloaded, events: int):
        self.pre, self.events = pre, events
        self.pids: dict[int, int] = {}
        self.controls: dict[int, int] = {}

    def emit(self, line: str) -> None:
        """One line to the controller: a single write below PIPE_BUF, so lines written by
        the server and its vehicles never interleave."""
        os.write(self.events, (line + "\n").encode())

    def command(self, line: str) -> None:
        verb, _, rest = line.partition(" ")
        index_text, _, arg = rest.partition(" ")
        index = int(index_text)
        if verb == "spawn":
            try:
                self.spawn(index)
            except (ValueError, RuntimeError, OSError) as exc:
                self.emit(f"failed {index} {exc}")
        elif verb == "send" and index in self.controls:
            with contextlib.suppress(BrokenPipeError):  # it died; its `exited` is on its way
                os.write(self.controls[index], (arg + "\n").encode())
        elif verb == "signal" and index in self.pids:
            os.kill(self.pids[index], int(arg))

    def spawn(self, index: int) -> None:
        if index in self.pids:
            raise ValueError(f"vehicle {index} is already running")
        if (threads := _threads()) != 1:
            raise RuntimeError(f"fork server has {threads} threads; forking now is unsafe")
        read, write = os.pipe()
        sys.stdout.flush()
        sys.stderr.flush()
        signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)  # pending until sigwait
        pid = os.fork()
        if pid == 0:
            self._child(index, read, write)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
        os.close(read)
        self.pids[index], self.controls[index] = pid, write
        self.emit(f"spawned {index} {pid}")

    def _child(self, index: int, read: int, write: int) -> None:
        """Vehicle `index`, in the forked process; never returns into the server's loop."""
        code = 1
        try:
            for fd in (0, write, *self.controls.values()):
                os.close(fd)
            die_with_parent()
            name_process(f"vehicle {index}")
            # Left open: its reader thread holds its lock until the process ends.
            serve(self.pre, index, self.emit, os.fdopen(read, "rb"))
            code = 0
        except BaseException:
            traceback.print_exc()
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)

    def reap(self) -> None:
        """Collect every vehicle that has exited and say so."""
        while self.pids:
            pid, status = os.waitpid(-1, os.WNOHANG)
            if pid == 0:
                return
            index = next(i for i, p in self.pids.items() if p == pid)
            del self.pids[index]
            os.close(self.controls.pop(index))
            self.emit(f"exited {index} {os.waitstatus_to_exitcode(status)}")

    def serve(self) -> None:
        """Follow the commands until stdin ends, then stop every vehicle."""
        pending = b""
        while True:
            readable, _, _ = select.select([0], [], [], POLL_S)
            self.reap()
            if not readable:
                continue
            chunk = os.read(0, 4096)
            if not chunk:
                break
            pending += chunk
            *lines, pending = pending.split(b"\n")
            for line in lines:
                try:
                    self.command(line.decode())
                except (ValueError, OSError) as exc:
                    print(f"fork server: {line!r}: {exc}", file=sys.stderr)
        self.stop()

    def stop(self) -> None:
        for pid in self.pids.values():
            os.kill(pid, signal.SIGTERM)
        deadline = time.monotonic() + GRACE_S
        while self.pids and time.monotonic() < deadline:
            time.sleep(POLL_S)
            self.reap()
        for pid in self.pids.values():
            os.kill(pid, signal.SIGKILL)
        while self.pids:
            time.sleep(POLL_S)
            self.reap()


def main(argv: list[str] | None = None) -> None:
    die_with_parent()
    name_process(SERVER_NAME)
    events = os.dup(1)
    os.dup2(2, 1)
    import torch

    torch.set_num_threads(1)  # before any op: no OpenMP team to lose in the fork
    from policies.process_setup import for_decisions

    for_decisions()  # inherited by every vehicle forked from here
    pre = preload(argv)
    gc.freeze()  # the collector never writes to what the vehicles share
    server = ForkServer(pre, events)
    server.emit("up")
    server.serve()


if __name__ == "__main__":
    main()
