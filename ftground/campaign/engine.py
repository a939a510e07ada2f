"""Flying a campaign on Dask: a local cluster of N worker processes, or the scheduler a user brings.

Only the flights not yet in the campaign folder are flown. At most a window of them is submitted at a
time (twice the cluster's threads, and a few), so a campaign of a million flights costs the scheduler no
more than one of a hundred. A worker that dies takes its flights with it; the scheduler gives them to
another worker (``distributed.scheduler.allowed-failures`` deaths per flight, then the flight is an error
row). Finished flights are written in batches (:meth:`Store.append`): every ``batch_rows`` flights or every
``batch_s`` seconds, and at the end or on Ctrl-C. A scheduler that goes away stops the run with
:class:`ClusterError` once what has finished is written; the same command goes on later.
"""

from __future__ import annotations

import logging
import re
import time
import traceback
import uuid
from dataclasses import dataclass, field
from typing import Any, Callable

from ftground.campaign.spec import Spec
from ftground.campaign.store import Store, git_version

SCHEDULER_RE = re.compile(r"(tcp|tls|inproc)://[A-Za-z0-9_.\-\[\]:]+:\d{1,5}")


#: the local cluster's settings (its scheduler and nannies in this process, its workers in theirs), for flights that
#: each hold a core for a second or more:
#: - no statistical profiler in the workers: a worker samples the stack of the flight it runs every 10 ms by default
#:   (for the dashboard, which a local campaign does not start); that takes the GIL from the flight 100 times a
#:   second and cost about 14 % more CPU per flight (measured: the same flights in a worker and in-process);
#: - the event loops' tick (20 ms by default: it only watches for a blocked loop), the system monitor (500 ms: the
#:   dashboard's CPU and network figures) and the nanny's memory check (100 ms) at 1 s, 2 s and 1 s: at the defaults
#:   this process (client, scheduler, nannies) spent 0.08-0.12 s of CPU per flight against 0.03 s with these, while
#:   a worker's CPU per flight did not change (6 flights a run, alternated); with a worker on each core that CPU is
#:   taken from the flights.
#: Workers of a cluster a user brings take these from the environment (README: DASK_DISTRIBUTED__WORKER__PROFILE__
#: ENABLED=False and the others).
WORKER_CONFIG = {"distributed.worker.profile.enabled": False,
                 "distributed.admin.tick.interval": "1s",
                 "distributed.admin.system-monitor.interval": "2s",
                 "distributed.worker.memory.monitor-interval": "1s"}


class ClusterError(RuntimeError):
    """The cluster could not be started or reached (one line)."""


def check_scheduler_address(address: str) -> str:
    """``tcp://HOST:PORT`` (or tls://); ValueError naming the address otherwise."""
    if not SCHEDULER_RE.fullmatch(address or "") or not 0 < int(address.rsplit(":", 1)[1]) < 65536:
        raise ValueError(f"--scheduler must look like tcp://HOST:PORT, got '{address}'")
    return address


def connect(workers: int | None = None, scheduler: str | None = None, timeout_s: float = 20.0):
    """A Dask client: on ``scheduler``, or on a new local cluster of ``workers`` processes, one thread each."""
    import dask
    from dask.distributed import Client, LocalCluster

    # the command says in one line what went wrong with the cluster; Dask's own tracebacks stay out of it
    for name in ["distributed", *[n for n in logging.root.manager.loggerDict if n.startswith("distributed.")]]:
        logging.getLogger(name).setLevel(logging.CRITICAL)
    if scheduler is not None:
        check_scheduler_address(scheduler)
        try:
            return Client(scheduler, timeout=f"{timeout_s}s")
        except (OSError, TimeoutError) as exc:
            raise ClusterError(f"cannot reach the Dask scheduler at {scheduler} ({type(exc).__name__})") from None
    n = workers or 1
    try:
        with dask.config.set(WORKER_CONFIG):  # the nannies hand their workers the config of their making
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                                   silence_logs=logging.ERROR)
    except (OSError, TimeoutError) as exc:
        raise ClusterError(f"cannot start a local Dask cluster of {n} workers ({exc})") from None
    return Client(cluster)


@dataclass
class Progress:
    total: int
    done_before: int
    done: int = 0
    unsafe: int = 0
    crashed: int = 0
    errors: int = 0
    flight_wall_s: float = 0.0
    t0: float = field(default_factory=time.monotonic)

    def add(self, row: dict[str, Any]) -> None:
        self.done += 1
        self.unsafe += not row.get("safe")
        self.crashed += bool(row.get("crashed"))
        self.errors += row.get("outcome") == "error"
        self.flight_wall_s += row.get("wall_s") or 0.0


def _error_row(flight: dict[str, Any], what: str) -> dict[str, Any]:
    from ftground.campaign.spec import replay_command

    row = dict(flight)
    row.update(outcome="error", error=what, replay=replay_command(flight), safe=False, crashed=False, on_pad=False,
               wall_s=0.0, finished_unix_s=time.time())
    return row


def run(spec: Spec, store: Store, *, workers: int | None = None, scheduler: str | None = None,
        batch_rows: int = 50, batch_s: float = 10.0, window: int | None = None,
        on_start: Callable[[Progress, Any], None] | None = None,
        on_row: Callable[[dict[str, Any], Progress], None] | None = None,
        fly: Callable[[dict[str, Any]], dict[str, Any]] | None = None) -> Progress:
    """Fly the flights of ``spec`` not yet in ``store``; returns the counts. KeyboardInterrupt: what has
    finished is written first, the rest is left for the next run."""
    from dask.distributed import as_completed

    if fly is None:
        from ftground.campaign.flight import fly
    done = store.done_ids()
    todo = [i for i in range(spec.n_flights) if i not in done]
    prog = Progress(total=spec.n_flights, done_before=len(done))
    if not todo:
        return prog
    git = git_version()
    client = connect(workers, scheduler)
    token = uuid.uuid4().hex[:8]
    buffer: list[dict[str, Any]] = []
    first_buffered = [0.0]

    def flush() -> None:
        if buffer:
            store.append(buffer)
            buffer.clear()

    try:
        if window is None:
            window = 2 * max(1, sum(client.nthreads().values())) + 4
        if on_start:
            on_start(prog, client)
        pending = iter(todo)
        inputs: dict[Any, dict[str, Any]] = {}

        def submit() -> Any | None:
            i = next(pending, None)
            if i is None:
                return None
            f = spec.flight(i)
            fut = client.submit(fly, f, key=f"flight-{spec.name}-{i}-{token}", pure=False)
            inputs[fut.key] = f
            return fut

        ac = as_completed([fut for fut in (submit() for _ in range(window)) if fut is not None])
        seen: set[int] = set(done)
        for fut in ac:
            flight = inputs.pop(fut.key)
            if fut.status == "cancelled":  # the scheduler went away (or forgot the task): nothing was flown
                flush()
                raise ClusterError(f"the Dask cluster dropped flight {flight['flight_id']} (scheduler lost?); "
                                   f"{len(seen)} flights are written, run the same command again to go on")
            if fut.status == "finished":
                row = fut.result()
            else:  # the flight's task itself failed (a worker killed it repeatedly, or it could not be sent)
                exc = fut.exception()
                row = _error_row(flight, "".join(traceback.format_exception(type(exc), exc, fut.traceback())))
            fut.release()
            nxt = submit()
            if nxt is not None:
                ac.add(nxt)
            if row["flight_id"] in seen:
                continue
            seen.add(row["flight_id"])
            row["git"] = git
            if not buffer:
                first_buffered[0] = time.monotonic()
            buffer.append(row)
            prog.add(row)
            if on_row:
                on_row(row, prog)
            if len(buffer) >= batch_rows or time.monotonic() - first_buffered[0] >= batch_s:
                flush()
        flush()
    except KeyboardInterrupt:
        flush()
        raise
    finally:
        _close(client, scheduler is None)
    return prog


def fly_local(flights: list[dict[str, Any]], workers: int = 1,
              on_row: Callable[[int, dict[str, Any]], None] | None = None) -> list[dict[str, Any]]:
    """The rows of ``flights`` (resolved spec flights) flown on a local process pool, in the order given.

    The benchmarks' path: the same flight and row as a campaign's, without a cluster or a folder."""
    from concurrent.futures import ProcessPoolExecutor

    from ftground.campaign.flight import fly

    rows: list[dict[str, Any]] = []
    pool = ProcessPoolExecutor(max_workers=workers) if workers > 1 else None
    try:
        for i, row in enumerate(pool.map(fly, flights) if pool else map(fly, flights)):
            rows.append(row)
            if on_row:
                on_row(i, row)
    finally:
        if pool:
            pool.shutdown(cancel_futures=True)
    return rows


def _close(client, local: bool) -> None:
    try:
        cluster = client.cluster if local else None
        client.close(timeout=10)
        if cluster is not None:
            cluster.close(timeout=10)
    except Exception:  # closing is best effort: the results are on disk already
        pass
