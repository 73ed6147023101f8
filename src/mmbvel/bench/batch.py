"""Batch benchmark: ``mmbvel batch`` on 4 rendered recordings with 1 worker and with 2, and the speed-up.

The recordings are rendered by ``mmbvel simulate-drive`` (urban, each its
own seed, so of equal length but not equal frames), then ``mmbvel batch``
runs on them once per worker count, each run a fresh process with a fresh
local cluster, as a user runs it. Each run's own report splits its time in
two: the start-up (the cluster's worker processes started and their
imports done) and the tracking (from the first task submitted to the last
row back); the speed-up is that of the tracking, and the whole commands'
wall times are reported beside it. Every run's OUT/NAME/ must be the same
bytes whatever the number of workers.

The commands run as subprocesses (``python -m mmbvel.cli.main``) of the
mmbvel this module belongs to, so the benchmark measures the command and
needs no import of the command line.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["SPEEDUP_TARGET", "check_batch_speed", "format_batch_speed", "run_batch_speed"]

#: 2 workers on 2 cores against 1 worker: the tracking at least this much faster
SPEEDUP_TARGET = 1.7

_TIMES = re.compile(r"mmbvel batch: (\d+) recordings in ([0-9.]+) s on .*\(start-up ([0-9.]+) s before them\)")


def _command(*argv) -> list[str]:
    return [sys.executable, "-m", "mmbvel.cli.main", *argv]


def _env() -> dict:
    """The environment of the subprocesses: this mmbvel first on the path."""
    env = dict(os.environ)
    src = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def _render(root: Path, n: int, duration: float, size: str, seed: int, parallel: int) -> None:
    """n recordings ROOT/drive_K/ by simulate-drive, ``parallel`` at a time."""
    pending = [_command("simulate-drive", "--scenario", "urban", "--duration", f"{duration:g}", "--size", size,
                        "--seed", str(seed + k), "-o", str(root / f"drive_{k + 1}")) for k in range(n)]
    running = []
    while pending or running:
        while pending and len(running) < parallel:
            running.append(subprocess.Popen(pending.pop(0), env=_env(), stdout=subprocess.DEVNULL,
                                            stderr=subprocess.PIPE, text=True))
        proc = running.pop(0)
        _, err = proc.communicate()
        if proc.returncode != 0:
            raise RuntimeError(f"simulate-drive failed ({proc.returncode}): {err.strip()}")


def _busy_cpu_seconds() -> float | None:
    """The CPU time all processes of the machine have used since boot (Linux's /proc/stat; None elsewhere)."""
    try:
        with open("/proc/stat") as fh:
            fields = [int(x) for x in fh.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0)  # idle and iowait
    return (sum(fields[:8]) - idle) / os.sysconf("SC_CLK_TCK")


def _wait_for_idle(limit: float, *, share: float = 0.05, window: float = 2.0) -> float:
    """Wait up to ``limit`` seconds for a ``window`` in which the machine's cores are busy under ``share``.

    Returns the seconds waited (at once off Linux).
    """
    t0 = time.perf_counter()
    cores = os.cpu_count() or 1
    while time.perf_counter() - t0 < limit:
        busy0 = _busy_cpu_seconds()
        if busy0 is None:
            break
        time.sleep(window)
        if (_busy_cpu_seconds() - busy0) / (window * cores) < share:
            break
    return time.perf_counter() - t0


def _own_cpu_seconds() -> float:
    import resource

    r = resource.getrusage(resource.RUSAGE_CHILDREN)  # the batch command and its workers, once reaped
    return r.ru_utime + r.ru_stime


def _batch(root: Path, out: Path, workers: int) -> dict:
    """One `mmbvel batch` run: its wall time, the start-up and tracking times it reports, and the others' load."""
    busy0, own0 = _busy_cpu_seconds(), _own_cpu_seconds()
    t0 = time.perf_counter()
    proc = subprocess.run(_command("batch", str(root), "-o", str(out), "--workers", str(workers)), env=_env(),
                          capture_output=True, text=True)
    wall = time.perf_counter() - t0
    busy1, own1 = _busy_cpu_seconds(), _own_cpu_seconds()
    other = None if busy0 is None or busy1 is None else max(busy1 - busy0 - (own1 - own0), 0.0) / wall
    if proc.returncode != 0:
        raise RuntimeError(f"mmbvel batch --workers {workers} failed ({proc.returncode}): {proc.stderr.strip()}")
    m = _TIMES.search(proc.stdout)
    if m is None:
        raise RuntimeError(f"mmbvel batch printed no timing line:\n{proc.stdout}")
    return {"workers": workers, "wall_s": wall, "startup_s": float(m.group(3)), "tracking_s": float(m.group(2)),
            "other_load": other}


def _task_times(out: Path) -> dict:
    """The sums of the tasks' wall and CPU times in OUT/summary.csv."""
    import csv

    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    return {"task_s": sum(float(r["seconds"]) for r in rows), "cpu_s": sum(float(r["cpu_seconds"]) for r in rows)}


def _outputs(out: Path) -> dict:
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.glob("*/*")) if p.parent.name != "logs"}


def run_batch_speed(*, recordings: int = 4, duration: float = 20.0, size: str = "256x192", workers=(1, 2),
                    repeats: int = 1, seed: int = 2017, wait_idle: float = 60.0, workdir=None,
                    progress=None) -> dict:
    """Time ``mmbvel batch`` on rendered recordings with each number of workers.

    Parameters
    ----------
    recordings : int
        Recordings rendered (urban drives of ``duration`` seconds at 30
        frames/s and ``size``, WxH).
    duration : float
    size : str
    workers : sequence of int
        The worker counts timed, in order; the speed-up is the first's
        tracking time over the last's.
    repeats : int
        Runs per worker count; the fastest is kept.
    seed : int
        The first recording's seed (the next ones count up).
    wait_idle : float
        Before each run, wait up to this many seconds for the machine to be
        idle (its cores under 5 % busy for 2 s; 0: start at once).
    workdir : str or Path, optional
        Keep the recordings and outputs here (default: a temporary folder,
        removed).
    progress : callable, optional
        Wraps the list of runs (a progress bar).

    Returns
    -------
    dict
        ``recordings``, ``frames`` (all of them), ``duration_s``, ``size``,
        ``cores``, ``render_s``; ``runs``: per worker count its fastest run
        (``workers``, ``wall_s``, ``startup_s``, ``tracking_s``; ``task_s``
        and ``cpu_s``, the sums of the tasks' wall and CPU times; ``busy``,
        ``cpu_s`` over the workers' tracking time: below 1 the workers
        waited, for a core taken by something else or for work;
        ``other_load``, the cores the machine's other processes kept busy
        on average during the command, None off Linux; ``waited_s`` for the
        machine to be idle before it);
        ``speedup`` (tracking), ``speedup_wall`` (the whole commands),
        ``identical`` (every run wrote the same bytes), ``target``.
    """
    import contextlib

    folder = (contextlib.nullcontext(workdir) if workdir is not None
              else tempfile.TemporaryDirectory(prefix="mmbvel-bench-batch-"))
    with folder as work:
        work = Path(work)
        root = work / "recordings"
        root.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        _render(root, recordings, duration, size, seed, parallel=max(os.cpu_count() or 1, 1))
        render_s = time.perf_counter() - t0
        frames = sum(1 for _ in root.glob("*/frames/*"))
        plan = [(n, k) for k in range(repeats) for n in workers]  # interleaved: a load from outside hits both
        best, reference, identical = {}, None, True
        for n, k in (progress(plan) if progress else plan):
            out = work / f"out_{n}_workers_{k + 1}"
            if out.exists():
                shutil.rmtree(out)
            waited = _wait_for_idle(wait_idle) if wait_idle > 0 else 0.0
            run = _batch(root, out, n)
            run["waited_s"] = waited
            run.update(_task_times(out))
            run["busy"] = run["cpu_s"] / (run["tracking_s"] * n)
            if n not in best or run["tracking_s"] < best[n]["tracking_s"]:
                best[n] = run
            written = _outputs(out)
            reference = written if reference is None else reference
            identical = identical and written == reference
    runs = [best[n] for n in dict.fromkeys(workers)]
    first, last = runs[0], runs[-1]
    return {"recordings": recordings, "frames": frames, "duration_s": duration, "size": size,
            "cores": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
            "render_s": render_s, "runs": runs, "speedup": first["tracking_s"] / last["tracking_s"],
            "speedup_wall": first["wall_s"] / last["wall_s"], "identical": identical, "target": SPEEDUP_TARGET}


def check_batch_speed(result: dict) -> list[str]:
    """The targets missed (empty: all met): the speed-up of 2 workers, and the same bytes from every run."""
    missed = []
    if not result["speedup"] >= result["target"]:
        missed.append(f"tracking speed-up {result['speedup']:.2f} x < {result['target']:g} x")
    if not result["identical"]:
        missed.append("the runs wrote different bytes")
    return missed


def format_batch_speed(result: dict) -> str:
    """The benchmark's report as text."""
    lines = [f"mmbvel batch on {result['recordings']} recordings ({result['frames']} frames, "
             f"{result['duration_s']:g} s "
             f"each at {result['size']}), {result['cores']} cores; rendered in {result['render_s']:.1f} s",
             f"{'workers':>7} {'tracking s':>11} {'start-up s':>11} {'command s':>10} {'frames/s':>9} "
             f"{'task CPU s':>10} {'busy %':>7} {'others':>7}"]
    for run in result["runs"]:
        lines.append(f"{run['workers']:>7} {run['tracking_s']:>11.2f} {run['startup_s']:>11.2f} {run['wall_s']:>10.2f} "
                     f"{result['frames'] / run['tracking_s']:>9.1f} {run['cpu_s']:>10.2f} {100 * run['busy']:>7.1f} "
                     + ("      -" if run["other_load"] is None else f"{run['other_load']:>7.2f}"))
    first, last = result["runs"][0]["workers"], result["runs"][-1]["workers"]
    lines.append(f"speed-up {last} workers / {first}: {result['speedup']:.2f} x tracking (start-up excluded), "
                 f"{result['speedup_wall']:.2f} x the whole command")
    lines.append("busy: the tasks' CPU time over the workers' tracking time (below 100 %: a worker waited); others: "
                 "the cores the machine's other processes took meanwhile (a shared machine: compare with care)")
    lines.append("outputs: " + ("the same bytes from every run" if result["identical"] else "DIFFER between runs"))
    missed = check_batch_speed(result)
    lines.append(f"target: tracking speed-up >= {result['target']:g} x: " + ("PASS" if not missed else
                                                                           "FAIL (" + "; ".join(missed) + ")"))
    return "\n".join(lines)
