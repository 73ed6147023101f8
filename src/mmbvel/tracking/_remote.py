"""An estimator in a process of its own: a stream's frames estimated on one core while the tracking runs on another.

In one process, the tracker's own work (the fault checks, the filter, the
exposure correction, the pose's covariance, the writers) and a thread
decoding frames ahead share the interpreter's lock with the estimator: on
a frames folder, track's loop runs at 60-70 % of the bare estimator's
rate. :class:`EstimatorProcess` runs the estimator in a child Python
process, on a CPU of its own, and hands it the frames through shared
memory (not through the socket: reading a 49 kB frame from one costs the
estimator's core about 40 us, a 307 kB one 300 us).
:func:`~mmbvel.tracking.track_frames` keeps several frames in flight, so
that the estimator waits for the tracking only where the tracking is the
slower. The estimates are those of the estimator in this process, frame
for frame: the child builds it from the same
:attr:`~mmbvel.Estimator.settings` and sees the same frames, resets and
order.

The child is started with the running interpreter (``python -c``, the
package's folder on its path), not by :mod:`multiprocessing`, so a script
without an ``if __name__ == "__main__"`` guard does not run again in it;
it ignores Ctrl-C (the parent stops it) and ends when the parent's end of
its socket closes, a parent killed too. It sends its results in batches
while frames are waiting (each message may wake the other process).
"""

from __future__ import annotations

import mmap
import os
import pickle
import socket
import subprocess
import sys
import tempfile
import time
from collections import deque
from multiprocessing.connection import Connection, wait
from multiprocessing.reduction import recv_handle, send_handle
from pathlib import Path

import numpy as np

__all__ = ["EstimatorProcess", "EstimatorProcessError", "estimator_process_available"]

_STATE_EVERY = 15  # frames between the child's reports of what the stream has learnt (the live view's status)
_START_TIMEOUT = 120.0  # s the child may take to import and build its estimator (a cold disk, a busy machine)


class EstimatorProcessError(RuntimeError):
    """The estimator's process could not start, or ended before it was asked to."""


def estimator_process_available() -> bool:
    """Whether an :class:`EstimatorProcess` can run here and is worth it: a POSIX system (a Unix socket that passes
    file descriptors), two or more cores for this thread, and a Python executable to start."""
    if os.name != "posix" or not hasattr(socket, "AF_UNIX") or not sys.executable:
        return False
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    return cores >= 2


class EstimatorProcess:
    """An :class:`~mmbvel.Estimator` in a child process, fed frames through shared memory.

    It stands in for the estimator it is made from where a
    :class:`~mmbvel.tracking.Tracker` uses one: :meth:`estimate` and
    :meth:`reset`, and the stream's state (:attr:`previous`, :attr:`stroke`,
    :attr:`turn_check`, :attr:`learnt_share`, :attr:`phase_drift`).
    :func:`~mmbvel.tracking.track_frames` given a tracker of one keeps
    several frames in flight (:meth:`submit`, :meth:`collect`), so that the
    child estimates while this process tracks, decodes and writes.

    Parameters
    ----------
    estimator : mmbvel.Estimator
        A fresh estimator (:attr:`~mmbvel.Estimator.fresh`): the child
        builds its twin from its :attr:`~mmbvel.Estimator.settings`. It is
        not used after.
    depth : int
        Frames in flight at most (default 8): :meth:`submit` refuses more. The child sends its results
        as soon as it has no frame waiting, and otherwise half a depth at
        a time: each message wakes this process, and a wake-up a frame
        costs the child's core about a tenth of a frame.
    shape : tuple of int, optional
        The frames' size (height, width), when known: the child builds the
        set-up for it (grids, windows, cubature: about 30 ms on the first
        frame of a size) while it starts, on a twin it then drops.
    pin : bool
        Keep the child on one CPU and the calling thread on the others
        (default True, where this thread may run on two or more; undone by
        :meth:`close`). Left to the scheduler, each wake-up of one by the
        other may move it onto the other's core: on two cores, track's loop
        (the main thread decoding) measured 64 % of the bare estimator's
        rate unpinned, 84 % pinned (medians of 30 interleaved pairs). Close
        the process (or use it as a context manager) to give this thread
        its CPUs back.

    Raises
    ------
    ValueError
        For an estimator that has seen frames, or a depth below 1.
    EstimatorProcessError
        When the child cannot be started.

    Notes
    -----
    :attr:`previous` and :attr:`stroke` are the estimator's after the last
    frame :meth:`collect`-ed; :attr:`turn_check`, :attr:`learnt_share` and
    :attr:`phase_drift` as the child last reported them (every 15 frames,
    a few frames ahead of those collected), and exactly the stream's after
    :meth:`close`. The child starts in about 0.3 s; :meth:`submit` waits
    for it the first time (:meth:`wait_ready` waits earlier).

    Examples
    --------
    >>> import mmbvel
    >>> from mmbvel.sim import render_frame, load_texture, SensorConfig
    >>> frame = render_frame(load_texture("polyhaven_asphalt_02"), SensorConfig(vc=25.0), u=40.0, v=2.0)
    >>> with EstimatorProcess(mmbvel.Estimator(25.0)) as est:
    ...     r = est.estimate(frame)
    >>> round(r.u), round(r.v)
    (40, 2)
    """

    def __init__(self, estimator, *, depth: int = 8, shape: tuple[int, int] | None = None, pin: bool = True):
        if not getattr(estimator, "fresh", False):
            raise ValueError("an EstimatorProcess starts from a fresh Estimator (one that has estimated no frame)")
        if int(depth) < 1:
            raise ValueError(f"depth must be at least 1, got {depth!r}")
        self.depth = int(depth)
        self.settings = estimator.settings
        self.vc = estimator.vc
        self.method = estimator.method
        self.speed_unit = estimator.speed_unit
        self.frame_interval = estimator.frame_interval
        self.stroke = estimator.stroke
        self.previous = None
        self.turn_check = estimator.turn_check
        self.learnt_share = estimator.learnt_share
        self.phase_drift = estimator.phase_drift
        self._reset = False
        self._in_flight = 0  # frames submitted and not collected
        self._results = deque()  # results received and not yet collected, oldest first
        self._ring = None  # (mmap, slot bytes, slots)
        self._submitted = 0
        self._ready = False
        self._closed = False
        warm = None if shape is None else tuple(int(n) for n in shape)
        self._conn, self._child = _start_child((self.settings, warm, max(1, self.depth // 2)))
        self._affinity = _pin(self._child.pid) if pin else None  # this thread's CPUs before, to give back

    # ------------------------------------------------------------- life
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):  # a process left running would outlive its user
        try:
            if not self._closed:
                self._child.kill()
        except Exception:
            pass

    def wait_ready(self, timeout: float = _START_TIMEOUT) -> float:
        """Wait until the child has built its estimator; the seconds waited. Raises :class:`EstimatorProcessError`."""
        t0 = time.perf_counter()
        if not self._ready:
            msg = self._receive(timeout, "start")
            if msg[0] != "ready":
                self._stop()
                raise EstimatorProcessError(f"the estimator's process could not build its estimator: {msg[1]}")
            self._ready = True
        return time.perf_counter() - t0

    def close(self) -> None:
        """Collect nothing more: take the stream's final state from the child and end it (idempotent)."""
        if self._closed:
            return
        try:
            if self._ready:  # (a frame is submitted only once the child is ready)
                while self._in_flight:
                    self.collect()
                self._conn.send(("close", self._reset))
                self._reset = False
                msg = self._receive(30.0, "close")
                if msg[0] == "state":
                    self._take_state(msg[1])
        except (EstimatorProcessError, OSError):
            pass
        finally:
            self._stop()

    def _unpin(self) -> None:
        """This thread's CPUs as they were (once)."""
        if self._affinity is not None:
            try:
                os.sched_setaffinity(0, self._affinity)
            except OSError:
                pass
            self._affinity = None

    def _stop(self) -> None:
        self._closed = True
        self._unpin()
        try:
            self._conn.close()
        except OSError:
            pass
        try:
            self._child.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self._child.kill()
            self._child.wait()
        if self._ring is not None:
            self._ring[0].close()
            self._ring = None

    @property
    def closed(self) -> bool:
        """Whether the child has ended (closed, or died)."""
        return self._closed

    @property
    def in_flight(self) -> int:
        """Frames submitted and not yet collected."""
        return self._in_flight

    # ------------------------------------------------------------- the estimator's calls
    def reset(self) -> None:
        """Forget the previous frame, as :meth:`mmbvel.Estimator.reset`: before the next frame submitted."""
        self._reset = True

    def estimate(self, frame):
        """Estimate one frame and wait for its result, as :meth:`mmbvel.Estimator.estimate` does.

        An exception the child's estimator raised is raised here as
        :class:`RuntimeError` with its type and message.
        """
        if self._in_flight:
            raise RuntimeError("estimate() with frames in flight: collect() them first")
        self.submit(frame)
        result, failure = self.collect()
        if failure is not None:
            raise RuntimeError(failure)
        return result

    def submit(self, frame) -> None:
        """Hand the child a frame (after a :meth:`reset`, if one was asked); :meth:`collect` gives its result."""
        if self._closed:
            raise EstimatorProcessError("the estimator's process is closed")
        if self._in_flight >= self.depth:
            raise RuntimeError(f"{self.depth} frames in flight (the depth): collect() one first")
        if not self._ready:
            self.wait_ready()
        frame = np.asarray(frame)
        slot = self._slot_for(frame)
        try:
            if slot is None:
                self._conn.send(("inline", frame, self._reset))
            else:
                mm, size, slots = self._ring
                view = np.ndarray(frame.shape, frame.dtype, buffer=mm, offset=slot * size)
                view[...] = frame
                self._conn.send(("frame", slot * size, frame.shape, frame.dtype.str, self._reset))
        except OSError as exc:
            raise self._died(f"while handing it a frame ({exc})") from None
        self._reset = False
        self._in_flight += 1
        self._submitted += 1

    def collect(self):
        """The oldest submitted frame's ``(result, failure)``: its EstimateResult, or None and ``"Type: message"``
        of the exception the child's estimator raised. Waits for it."""
        if not self._in_flight:
            raise RuntimeError("collect() with no frame in flight")
        if not self._results:
            msg = self._receive(None, "estimate")
            self._results.extend(msg[1])
        self._in_flight -= 1
        kind, payload, previous, stroke, state = self._results.popleft()
        self.previous = previous
        self.stroke = stroke
        if state is not None:
            self._take_state(state)
        return (payload, None) if kind == "ok" else (None, payload)

    # ------------------------------------------------------------- inside
    def _slot_for(self, frame) -> int | None:
        """The ring's slot for the next frame (the ring made on the first), or None for a frame too big for it."""
        if self._ring is None:
            size = -(-max(frame.nbytes, 1) // 64) * 64
            slots = self.depth
            fd, path = tempfile.mkstemp(prefix="mmbvel-frames-", dir=_shm_dir())
            try:
                os.unlink(path)  # the two mappings hold it; nothing is left behind, whatever ends the processes
                os.ftruncate(fd, size * slots)
                mm = mmap.mmap(fd, size * slots)
                self._conn.send(("ring", size * slots))
                send_handle(self._conn, fd, self._child.pid)
            except OSError as exc:
                raise self._died(f"while sharing the frames' memory ({exc})") from None
            finally:
                os.close(fd)
            self._ring = (mm, size, slots)
        mm, size, slots = self._ring
        if frame.nbytes > size or frame.dtype.hasobject:  # (objects cannot live in shared memory: pickled)
            return None
        return self._submitted % slots  # its last frame is collected: at most depth are in flight

    def _take_state(self, state) -> None:
        self.turn_check, self.learnt_share, self.phase_drift = state

    def _receive(self, timeout, what: str):
        """The child's next message; :class:`EstimatorProcessError` if it ended (or said nothing in ``timeout`` s)."""
        try:
            if timeout is not None and not wait([self._conn], timeout):  # (a child that ends closes it: readable)
                self._child.kill()
                raise EstimatorProcessError(f"the estimator's process did not answer in {timeout:g} s ({what})")
            return self._conn.recv()
        except (EOFError, OSError):
            raise self._died(f"during {what}") from None

    def _died(self, when: str) -> EstimatorProcessError:
        code = self._child.poll()
        if code is None:
            try:
                code = self._child.wait(timeout=2)
            except subprocess.TimeoutExpired:
                code = "still running"
        self._closed = True
        self._unpin()
        return EstimatorProcessError(f"the estimator's process ended {when} (exit status {code}); its messages, if "
                                     "any, are above")


def _pin(pid: int) -> set | None:
    """Put the child ``pid`` on one of this thread's CPUs (the one it runs on, if it can be read) and this thread
    on the others; this thread's CPUs before, or None where nothing was pinned."""
    try:
        cpus = os.sched_getaffinity(0)
    except (AttributeError, OSError):
        return None
    if len(cpus) < 2:
        return None
    cpu = max(cpus)
    try:  # the CPU the child last ran on (/proc/PID/stat's 39th field): several tracks' children spread out
        last = int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[36])
        if last in cpus:
            cpu = last
    except (OSError, ValueError, IndexError):
        pass
    try:
        os.sched_setaffinity(pid, {cpu})
        os.sched_setaffinity(0, cpus - {cpu})
    except OSError:
        return None
    return cpus


def _shm_dir() -> str | None:
    """Where the frames' memory lives: a memory-backed folder where there is one."""
    return "/dev/shm" if os.path.isdir("/dev/shm") and os.access("/dev/shm", os.W_OK) else None


def _start_child(settings):
    """Start the child on one end of a socket pair, send it the settings (and the shape to warm up for);
    (connection, Popen)."""
    parent, child = socket.socketpair()
    package_root = str(Path(__file__).resolve().parents[2])  # the folder holding this mmbvel
    env = dict(os.environ)
    env["PYTHONPATH"] = package_root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    code = f"from mmbvel.tracking._remote import _serve; _serve({child.fileno()})"
    try:
        proc = subprocess.Popen([sys.executable, "-c", code], pass_fds=(child.fileno(),), env=env,
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
    except (OSError, ValueError) as exc:
        parent.close()
        raise EstimatorProcessError(f"the estimator's process could not start: {exc}") from None
    finally:
        child.close()
    conn = Connection(parent.detach())
    try:
        conn.send(settings)
    except (OSError, pickle.PicklingError, TypeError, AttributeError) as exc:
        conn.close()
        proc.kill()
        proc.wait()
        raise EstimatorProcessError(f"the estimator's settings could not be sent to its process: {exc}") from None
    return conn, proc


# ---------------------------------------------------------------- the child
def _serve(fd: int) -> None:
    """The child's loop: build the estimator, then estimate each frame handed over until told to close."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle: it closes this process
    conn = Connection(fd)
    try:
        _estimate_frames(conn)
    except (EOFError, OSError):  # the parent is gone (it closed its end, or was killed): nothing to say to it
        pass


def _estimate_frames(conn) -> None:
    """:func:`_serve`'s work on the connection ``conn``."""
    try:
        settings, warm, batch = conn.recv()
        from ..estimator import Estimator

        est = Estimator(**settings)
        if warm is not None:  # the set-up for the size is shared (cached by size): a twin's frame builds it
            noise = np.random.default_rng(0).integers(0, 256, warm, dtype=np.uint8)
            Estimator(**settings).estimate(noise)
    except EOFError:
        return
    except Exception as exc:
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
        return
    conn.send(("ready", None))
    ring = None
    seen = 0
    results = []
    while True:
        if results and (len(results) >= batch or not conn.poll()):
            conn.send(("results", results))
            results = []
        msg = conn.recv()
        kind = msg[0]
        if kind == "ring":
            handle = recv_handle(conn)
            ring = mmap.mmap(handle, msg[1])
            os.close(handle)
            continue
        if kind == "close":
            if msg[1]:
                est.reset()
            conn.send(("state", _state(est)))
            return
        if kind == "frame":
            _, offset, shape, dtype, reset = msg
            frame = np.ndarray(shape, np.dtype(dtype), buffer=ring, offset=offset).copy()
        else:
            _, frame, reset = msg
        if reset:
            est.reset()
        try:
            out, payload = "ok", est.estimate(frame)
        except Exception as exc:  # the tracker reports it on the frame's row, as it would in one process
            out, payload = "failed", f"{type(exc).__name__}: {exc}"
        seen += 1
        state = _state(est) if seen % _STATE_EVERY == 0 else None
        results.append((out, payload, est.previous, est.stroke, state))


def _state(est):
    return est.turn_check, est.learnt_share, est.phase_drift
