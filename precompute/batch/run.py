"""The batch driver: every preset's blocks on ``dask.distributed``, merged into bundles as they finish.

:func:`run_batch` plans the presets (:mod:`.plan`), starts a
``LocalCluster`` of N worker processes (or connects to a running scheduler),
submits the blocks (:func:`.tasks.run_block`) and, whenever a preset's last
block arrives, writes its bundle here through the bake's writers
(:mod:`.merge`). Finished blocks are kept in a work directory next to the
bundles (``OUT_DIR/.batch-work/NAME-DIGEST/``) until their bundle is written,
so ``resume`` picks up where a stopped batch left off.

A preset that fails (a bad file, an existing bundle, an error in a block)
is reported with its one-line error and the others go on. A cancel (SIGINT,
SIGTERM through :func:`precompute.core.signals.cancel_by_exception`) cancels
every task and closes the cluster; the bundles written so far are complete,
the one being written is not left behind (the writer's atomic commit), the
work directory holds only whole blocks.

``dask.distributed`` is imported when a batch runs, not when this module
loads: the CLI lists ``batch`` without it installed.
"""

from __future__ import annotations

import json
import os
import pickle
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

from ..bundle import check_output
from ..core import atomic
from ..core.errors import CancelledError, InputError, LoomlightError
from .merge import write_preset
from .plan import VISIBILITY_BLOCK, PresetPlan, duplicate_names, inputs_of, plan_preset
from .tasks import TaskResult, TaskSpec, run_block

#: The work directory's name inside the output folder.
WORK_DIR = ".batch-work"

#: Default number of local worker processes.
DEFAULT_WORKERS = 2

#: The environment variables that set the BLAS/OpenMP thread counts (dask sets them to 1 in its workers).
BLAS_THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


@dataclass
class Outcome:
    """What became of one preset of a batch.

    Attributes
    ----------
    preset : str
        Its name (or the file, when it did not load).
    status : {"baked", "skipped", "failed", "cancelled"}
    bundle : Path or None
    seconds : float
        Wall-clock seconds from submission to the written bundle.
    workers : list of str
        ``host:pid`` of the processes that ran its blocks.
    error : str
        The one-line error of a failed preset.
    blocks : int
        Blocks the preset was split into; ``reused`` of them came from the work directory.
    """

    preset: str
    status: str = "pending"
    bundle: Optional[Path] = None
    seconds: float = 0.0
    workers: list = field(default_factory=list)
    error: str = ""
    blocks: int = 0
    reused: int = 0


def one_line(exc: BaseException) -> str:
    """An exception as one line (a LoomlightError by its message, anything else with its type)."""
    text = "; ".join(part.strip() for part in str(exc).splitlines() if part.strip())
    return text if isinstance(exc, LoomlightError) else f"{type(exc).__name__}: {text}"


# ------------------------------------------------------------------ work directory
def work_dir(out_dir: Path, plan: PresetPlan) -> Path:
    """The folder of a preset's finished blocks."""
    return Path(out_dir) / WORK_DIR / plan.key


def save_block(folder: Path, result: TaskResult) -> None:
    """Keep a finished block (written to a temporary name and renamed: never half a file)."""
    folder.mkdir(parents=True, exist_ok=True)
    atomic.write_bytes(folder / f"{result.block.name}.pkl", pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL))


def load_blocks(folder: Path, plan: PresetPlan) -> dict:
    """The plan's blocks already in ``folder`` (block name → TaskResult); unreadable files are ignored."""
    found = {}
    for b in plan.blocks:
        path = folder / f"{b.name}.pkl"
        if not path.is_file():
            continue
        try:
            with open(path, "rb") as f:
                r = pickle.load(f)
        except Exception:  # a file from another version: bake the block again
            continue
        if isinstance(r, TaskResult) and r.block == b:
            found[b.name] = r
    return found


def bundle_digest(out: Path) -> Optional[str]:
    """The ``provenance.preset_sha256`` of an existing bundle (None if it has none or cannot be read)."""
    try:
        return json.loads((out / "bundle.json").read_text(encoding="utf-8"))["provenance"].get("preset_sha256")
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None


# ------------------------------------------------------------------ driver
class Batch:
    """The state of one batch run (see :func:`run_batch`)."""

    def __init__(self, out_dir: Path, *, resume: bool, force: bool, events: Optional[Callable],
                 max_memory=None, threads: Optional[int] = None):
        self.out_dir, self.resume, self.force = out_dir, resume, force
        self.events, self.max_memory, self.threads = events, max_memory, threads
        self.plans: list = []
        self.outcomes: dict = {}
        self.results: dict = {}
        self.started: dict = {}
        #: Submitted future → (plan, block).
        self.futures: dict = {}

    def emit(self, plan: Optional[PresetPlan], message: str) -> None:
        """Report progress: the preset's share of its blocks done, and the whole batch's."""
        if self.events is None:
            return
        done = total = 0
        for p in self.plans:
            n = len(p.blocks) + 1  # + the bundle
            total += n
            o = self.outcomes[p.key]
            done += n if o.status in ("baked", "skipped", "failed") else len(self.results.get(p.key, {}))
        event = {"preset": plan.name if plan else "", "message": message,
                 "fraction": 0.0, "overall": round(done / total, 4) if total else 1.0}
        if plan is not None:
            o = self.outcomes[plan.key]
            n = len(plan.blocks) + 1
            k = n if o.status in ("baked", "skipped", "failed") else len(self.results.get(plan.key, {}))
            event["fraction"] = round(k / n, 4)
        self.events(event)

    def fail(self, key: str, error: str) -> None:
        """Mark a preset failed with its one-line error."""
        o = self.outcomes[key]
        o.status, o.error = "failed", error

    def prepare(self, plan: PresetPlan) -> bool:
        """Decide what to do with a planned preset; True when it has blocks to run."""
        o = self.outcomes[plan.key]
        o.blocks = len(plan.blocks)
        folder = work_dir(self.out_dir, plan)
        if plan.out.exists() and self.resume and not self.force:
            if bundle_digest(plan.out) == plan.digest:
                o.status, o.bundle = "skipped", plan.out
                return False
            self.fail(plan.key, f"{plan.out.name} exists but was made from another version of the preset; "
                                "use --force to replace it")
            return False
        try:
            check_output(plan.out, self.force)
        except LoomlightError as exc:
            self.fail(plan.key, one_line(exc))
            return False
        if not self.resume or self.force:
            shutil.rmtree(folder, ignore_errors=True)
        self.results[plan.key] = load_blocks(folder, plan)
        o.reused = len(self.results[plan.key])
        return True

    def finished(self, plan: PresetPlan, result: TaskResult) -> None:
        """Keep a finished block; write the bundle when it was the preset's last."""
        o = self.outcomes[plan.key]
        save_block(work_dir(self.out_dir, plan), result)
        self.results[plan.key][result.block.name] = result
        if result.worker not in o.workers:
            o.workers.append(result.worker)
        self.emit(plan, f"{result.block.name} done on {result.worker} ({result.seconds:.1f} s)")
        if len(self.results[plan.key]) == len(plan.blocks):
            self.write(plan)

    def write(self, plan: PresetPlan) -> None:
        """Merge and write a preset's bundle (a failure marks the preset failed)."""
        o = self.outcomes[plan.key]
        try:
            o.bundle = write_preset(plan, self.results[plan.key], force=self.force, max_memory=self.max_memory)
        except (CancelledError, KeyboardInterrupt):
            raise
        except Exception as exc:  # noqa: BLE001 - one preset's failure is reported, the batch goes on
            self.fail(plan.key, one_line(exc))
            self.emit(plan, f"failed: {o.error}")
            return
        o.status, o.seconds = "baked", time.perf_counter() - self.started.get(plan.key, time.perf_counter())
        shutil.rmtree(work_dir(self.out_dir, plan), ignore_errors=True)
        self.emit(plan, f"wrote {o.bundle.name}")


def connect(workers: Optional[int], scheduler: Optional[str], timeout: Optional[float]):
    """(client, cluster or None): a ``LocalCluster`` of ``workers`` processes on loopback, or a running scheduler."""
    try:
        import dask
        from dask.distributed import Client, LocalCluster
    except ImportError as exc:
        raise InputError("batch needs dask[distributed] (pip install -r requirements.txt)") from exc
    if scheduler:
        try:
            return Client(scheduler, timeout=timeout or 30, set_as_default=False), None
        except (OSError, TimeoutError) as exc:
            raise InputError(f"cannot reach the dask scheduler at {scheduler}: {one_line(exc)}") from None
    # dask starts workers with 1 BLAS thread; the transport's float32 sums round differently with another
    # BLAS thread count, so local workers keep this process's (bytes equal to `bake` here; docs/farm.md).
    blas = {f"distributed.nanny.pre-spawn-environ.{k}": None for k in BLAS_THREAD_VARIABLES}
    with dask.config.set(blas):
        cluster = LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None, silence_logs=40)
    return Client(cluster, set_as_default=False), cluster


def run_batch(presets, out_dir, *, workers: Optional[int] = None, scheduler: Optional[str] = None,
              resume: bool = False, force: bool = False, events: Optional[Callable] = None,
              max_memory=None, threads: Optional[int] = None, timeout: Optional[float] = None,
              visibility_block: int = VISIBILITY_BLOCK, volume_only: bool = False) -> list:
    """Bake every preset into ``out_dir/NAME.loom`` on dask.distributed.

    Parameters
    ----------
    presets : sequence of path-like
        Preset files.
    out_dir : path-like
        Folder of the bundles (made if missing); the work directory is inside it.
    workers : int, optional
        Worker processes of the local cluster (default :data:`DEFAULT_WORKERS`).
    scheduler : str, optional
        ``tcp://HOST:PORT`` of a running ``dask scheduler`` instead of a local cluster.
    resume : bool
        Skip bundles made from the same preset and blocks kept from an earlier run.
    force : bool
        Replace existing bundles and start every block afresh.
    events : callable, optional
        Called with a dict ``preset``, ``fraction`` (of that preset), ``overall``, ``message``.
    max_memory : float, optional
        Memory budget in GiB of each bundle's estimate (checked when it is written).
    threads : int, optional
        Ray tracing threads per task (default: the CPUs over the local workers; all of a farm node's).
    timeout : float, optional
        Seconds the whole batch may take; the presets not done by then fail.
    visibility_block : int
        Directions per visibility task of a heightfield preset.
    volume_only : bool
        Bake each preset's knit volume alone, the bundle of the ``volume``
        command (``batch --volume``); a preset without strands fails.

    Returns
    -------
    list of Outcome
        One per preset, in the order given.
    """
    out_dir = Path(out_dir).expanduser().absolute()
    if not presets:
        raise InputError("batch needs at least one preset")
    if workers is not None and (isinstance(workers, bool) or int(workers) < 1):
        raise InputError(f"--local must be a whole number >= 1, got {workers!r}")
    out_dir.mkdir(parents=True, exist_ok=True)
    batch = Batch(out_dir, resume=resume, force=force, events=events, max_memory=max_memory, threads=threads)
    order = []
    for i, path in enumerate(presets):
        try:
            plan = plan_preset(path, out_dir, visibility_block=visibility_block, volume_only=volume_only)
        except LoomlightError as exc:
            key = f"#{i}"
            batch.outcomes[key] = Outcome(str(path), status="failed", error=one_line(exc))
            order.append(key)
            continue
        batch.plans.append(plan)
        batch.outcomes[plan.key] = Outcome(plan.name)
        order.append(plan.key)
    dup = duplicate_names(batch.plans)
    for plan in batch.plans:
        if plan.name in dup:
            batch.fail(plan.key, f"preset name {plan.name!r} is used by {len(dup[plan.name])} of the presets; "
                                 "their bundles would collide")
    todo = [p for p in batch.plans if batch.outcomes[p.key].status == "pending" and batch.prepare(p)]
    if todo:
        n = int(workers or DEFAULT_WORKERS)
        if threads is None and not scheduler:
            threads = max(1, (os.cpu_count() or 1) // n)
        batch.threads = threads
        client, cluster = connect(n, scheduler, timeout)
        try:
            submit_and_collect(client, batch, todo, timeout)
        except BaseException:
            client.cancel(list(batch.futures), force=True)
            for p in todo:
                o = batch.outcomes[p.key]
                if o.status == "pending":
                    o.status = "cancelled"
            raise
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    for plan in batch.plans:
        if batch.outcomes[plan.key].status == "skipped":
            batch.emit(plan, f"{plan.out.name} is up to date")
    return [batch.outcomes[k] for k in order]


def submit_and_collect(client, batch: Batch, todo, timeout: Optional[float]) -> None:
    """Submit the blocks of the presets ``todo`` and handle them as they finish."""
    from dask.distributed import as_completed

    futures = batch.futures
    for plan in todo:
        batch.started[plan.key] = time.perf_counter()
        have = batch.results[plan.key]
        made: dict = {}  # block name → its result or future (what a merging block takes; blocks come in order)
        for b in plan.blocks:
            spec = TaskSpec(plan.preset, plan.digest, b, batch.threads, volume_only=plan.kind == "volume")
            if b.name in have:
                made[b.name] = have[b.name]
                continue
            key = f"{plan.key}-{b.name}-{time.time_ns()}"
            inputs = [made[x.name] for x in inputs_of(plan, b)]
            fut = client.submit(run_block, spec, *inputs, key=key, pure=False, retries=0)
            futures[fut] = (plan, b)
            made[b.name] = fut
        batch.emit(plan, f"{len(plan.blocks) - len(have)} of {len(plan.blocks)} blocks submitted")
        if len(have) == len(plan.blocks):  # every block kept from an earlier run
            batch.write(plan)
    if not futures:
        return
    try:
        for fut in as_completed(list(futures), loop=client.loop, timeout=timeout):
            plan, block = futures[fut]
            if batch.outcomes[plan.key].status != "pending":
                continue
            try:
                result = fut.result()
            except (CancelledError, KeyboardInterrupt):
                raise
            except Exception as exc:  # noqa: BLE001 - the block's error fails its preset only
                batch.fail(plan.key, f"{block.name}: {one_line(exc)}")
                client.cancel([f for f, (p, _) in futures.items() if p.key == plan.key and not f.done()])
                batch.emit(plan, f"failed: {batch.outcomes[plan.key].error}")
                continue
            batch.finished(plan, result)
    except TimeoutError:
        for plan in todo:
            if batch.outcomes[plan.key].status == "pending":
                batch.fail(plan.key, f"not done within the batch's {timeout:g} s")
        client.cancel(list(futures), force=True)
