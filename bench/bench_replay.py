"""Replay into the Working Memory: throughput, cost per action as memory grows, size.

Prints, for synthetic actions (seeded; 5 objects of the Atlas class ``cup`` moved
between 3-5 places 0.5 m apart on a table at z = 0.8 m, 25 trajectory samples each):

1. SQLite, one action per :meth:`~working_memory.store.WorkingMemory.learn` call
   (one durable commit per action): actions per second;
2. SQLite, ``--batch`` actions per ``learn`` call (one durable commit per batch):
   actions per second (goal: at least 500);
3. the same two on PostgreSQL, when ``--postgres URL`` is given or
   ``$KNOWLEDGE_TEST_POSTGRES`` is set (in scratch databases ``knowledge_bench_*``
   created on that server and dropped at the end, even on error);
4. the median wall time of one single-action ``learn`` (one commit) after 10,
   1 000 and ``--large`` (100 000) earlier actions in the scene, the scene filled
   with batches of 1 000 (goal: after 100 000 within 1.5x of after 10);
5. the database size per action after that fill (SQLite file plus ``-wal`` after
   ``PRAGMA wal_checkpoint(TRUNCATE)``; on PostgreSQL the growth of
   ``pg_database_size`` over a fill of ``--pg-fill`` actions);
6. end to end: :func:`integration.replay.replay` of the tracking protocol's CSV
   logs (90 demonstrations) with batch 1 and ``--batch``, and the share of it that
   is reading + extraction + classification.

Every figure stands beside a baseline measured in the same run, into the same
kind of database with the same engine settings
(:func:`working_memory.engine.make_engine`: SQLite WAL, ``synchronous=FULL``,
``BEGIN IMMEDIATE``) and the same commit policy: a bare SQLAlchemy Core insert of
one row per action into a small table (a few float/int columns and one
``LargeBinary`` holding the action's trajectory encoded as the store encodes it,
the encoding done inside the timed loop as the store does it). The ratio is
Working Memory time / baseline time. Throughputs are the best of 3 runs, each
into fresh databases; costs per action are medians over ``--probes`` calls, the
store's and the baseline's calls interleaved so both see the same machine noise.

Run: ``python bench/bench_replay.py [--quick] [--postgres URL]``; ``--markdown FILE``
also writes the summary table as Markdown.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import logging
import os
import secrets
import sqlite3
import statistics
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np
from sqlalchemy import (
    Column,
    Engine,
    Float,
    Integer,
    LargeBinary,
    MetaData,
    String,
    Table,
    create_engine,
    insert,
    text,
)
from sqlalchemy.engine import make_url

from knowledge.records.action import ActionRecord
from knowledge.records.scene import ObjectSpec, Scene, Surface
from knowledge.trajectories.trajectory import Trajectory
from working_memory.engine import make_engine, resolve_url
from working_memory.models import encode_trajectory
from working_memory.store import ObservedAction, WorkingMemory

logger = logging.getLogger("bench_replay")

POSTGRES_ENV = "KNOWLEDGE_TEST_POSTGRES"
OBJECTS = tuple(f"obj{i}" for i in range(5))
CLASS_NAME = "cup"
GRASP = "handle"
N_SAMPLES = 25
TABLE_Z = 0.8
PLACE_SPACING = 0.5
PLACE_NOISE = 0.01
P_PUSH, P_ARBITRARY, P_ROTATION = 0.2, 0.3, 0.2
WARMUP = 10  # actions learned (untimed) into each fresh scene before a throughput run
REPEATS = 3
FILL_BATCH = 1000

Pair = tuple[ActionRecord, Trajectory]


# ------------------------------------------------------------------ synthetic actions


class ActionSource:
    """Seeded synthetic actions, in time order (1 s apart, 0.5 s long).

    Parameters
    ----------
    seed : int
        Seeds the places and every action; one seed gives one sequence.
    """

    def __init__(self, seed: int):
        self.rng = np.random.default_rng(seed)
        n_places = int(self.rng.integers(3, 6))
        self.places = np.c_[PLACE_SPACING * np.arange(n_places), np.zeros(n_places),
                            np.full(n_places, TABLE_Z)]
        self._s = np.linspace(0.0, 1.0, N_SAMPLES)[:, None]
        self._q = np.tile([0.0, 0.0, 0.0, 1.0], (N_SAMPLES, 1))
        self._dt = np.linspace(0.0, 0.5, N_SAMPLES)
        self.n = 0

    def take(self, n: int) -> list[Pair]:
        """The next ``n`` actions with their trajectories."""
        rng, k = self.rng, len(self.places)
        obj = rng.integers(0, len(OBJECTS), n)
        ends = rng.integers(0, k, (n, 2))
        noise = rng.normal(0.0, PLACE_NOISE, (n, 2, 3))
        push = rng.random(n) < P_PUSH
        arbitrary = rng.random(n) < P_ARBITRARY
        rotation = rng.random(n) < P_ROTATION
        acc = rng.lognormal(0.0, 0.5, n)
        speed = rng.random(n) * 0.3
        out = []
        for j in range(n):
            t0 = float(self.n)
            sp = self.places[ends[j, 0]] + noise[j, 0]
            ep = self.places[ends[j, 1]] + noise[j, 1]
            rec = ActionRecord(
                object=OBJECTS[obj[j]], class_name=CLASS_NAME, t_start=t0, t_end=t0 + 0.5,
                mode="push" if push[j] else "lift",
                path="arbitrary" if arbitrary[j] else "constrained",
                rotation=bool(rotation[j]), max_acceleration=float(acc[j]),
                pickup_speed=float(speed[j]), start_position=tuple(float(v) for v in sp),
                end_position=tuple(float(v) for v in ep), grasp=GRASP)
            out.append((rec, Trajectory(t0 + self._dt, sp + self._s * (ep - sp), self._q,
                                        name=rec.object)))
            self.n += 1
        return out


def bench_scene(name: str) -> Scene:
    """The synthetic scene: a table top at z = 0.8 m and the five cups."""
    table = Surface("table", np.array([1.0, 0.0, TABLE_Z]), np.array([0.0, 0.0, 1.0]),
                    np.array([3.0, 1.5]))
    return Scene(name=name, surfaces=(table,),
                 objects={o: ObjectSpec(CLASS_NAME, GRASP) for o in OBJECTS})


# ------------------------------------------------------------------------- targets


class Target(Protocol):
    """Somewhere actions are written to, one transaction per :meth:`write` call."""

    def write(self, pairs: Sequence[Pair]) -> None: ...

    def close(self) -> None: ...


class StoreTarget:
    """A fresh scene of a Working Memory; :meth:`write` is one ``learn`` call."""

    def __init__(self, url: str, scene: str, n_total: int):
        self.memory = WorkingMemory(url)
        self.scene = scene
        self.memory.create_scene(bench_scene(scene))
        digest = hashlib.sha256(f"bench_replay:{scene}".encode()).hexdigest()
        self.recording_id = self.memory.add_recording(
            scene, digest, source=f"synthetic:{scene}", format="synthetic", n_actions=n_total).id
        self.done = 0

    def write(self, pairs: Sequence[Pair]) -> None:
        items = [ObservedAction(self.recording_id, self.done + j, rec, tr)
                 for j, (rec, tr) in enumerate(pairs)]
        self.memory.learn(self.scene, items)
        self.done += len(items)

    def close(self) -> None:
        self.memory.close()


class BaselineTarget:
    """A bare SQLAlchemy Core table; :meth:`write` inserts one row per action in one transaction."""

    def __init__(self, engine: Engine, table: str):
        self.engine = engine
        md = MetaData()
        self.table = Table(
            table, md,
            Column("id", Integer, primary_key=True),
            Column("recording_id", Integer, nullable=False),
            Column("idx", Integer, nullable=False),
            Column("t_start", Float), Column("t_end", Float),
            Column("mode", String(10)),
            Column("max_acceleration", Float), Column("pickup_speed", Float),
            Column("n_samples", Integer),
            Column("trajectory", LargeBinary))
        md.create_all(engine)
        self.done = 0

    def write(self, pairs: Sequence[Pair]) -> None:
        rows = []
        for j, (rec, tr) in enumerate(pairs):
            t_bytes, pose_bytes = encode_trajectory(tr.t, tr.position, tr.orientation)
            rows.append({"recording_id": 1, "idx": self.done + j, "t_start": rec.t_start,
                         "t_end": rec.t_end, "mode": rec.mode,
                         "max_acceleration": rec.max_acceleration,
                         "pickup_speed": rec.pickup_speed, "n_samples": len(tr.t),
                         "trajectory": t_bytes + pose_bytes})
        with self.engine.begin() as conn:
            conn.execute(insert(self.table), rows if len(rows) > 1 else rows[0])
        self.done += len(rows)

    def close(self) -> None:
        pass


class Backend(Protocol):
    """Makes fresh Working Memory scenes and fresh baseline tables of one database kind."""

    name: str

    def store(self, tag: str, n_total: int) -> StoreTarget: ...

    def baseline(self, tag: str) -> BaselineTarget: ...


class SQLiteBackend:
    """Every store and every baseline in a new SQLite file of its own."""

    name = "SQLite"

    def __init__(self, folder: Path):
        self.folder = folder

    def store(self, tag: str, n_total: int) -> StoreTarget:
        return StoreTarget(f"sqlite:///{self.folder / f'store-{tag}.db'}", f"bench-{tag}", n_total)

    def baseline(self, tag: str) -> BaselineTarget:
        return BaselineTarget(make_engine(f"sqlite:///{self.folder / f'base-{tag}.db'}"), "rows")


class PostgresBackend:
    """Stores in one scratch database (a new scene each), baselines in another (a new table each)."""

    name = "PostgreSQL"

    def __init__(self, store_url: str, baseline_url: str):
        self.store_url = store_url
        self.base_engine = make_engine(baseline_url)

    def store(self, tag: str, n_total: int) -> StoreTarget:
        return StoreTarget(self.store_url, f"bench-{tag}", n_total)

    def baseline(self, tag: str) -> BaselineTarget:
        return BaselineTarget(self.base_engine, f"rows_{tag.replace('-', '_')}")


@contextlib.contextmanager
def scratch_postgres(server_url: str) -> Iterator[Callable[[str], str]]:
    """Yield a function making scratch databases on the server; all are dropped at the end."""
    server = make_url(resolve_url(server_url))
    admin = create_engine(server, isolation_level="AUTOCOMMIT")
    token = f"{os.getpid()}_{secrets.token_hex(4)}"
    created: list[str] = []

    def new(suffix: str) -> str:
        name = f"knowledge_bench_{token}_{suffix}"
        with admin.connect() as conn:
            conn.execute(text(f'CREATE DATABASE "{name}"'))
        created.append(name)
        logger.info("created scratch database %s", name)
        return server.set(database=name).render_as_string(hide_password=False)

    try:
        yield new
    finally:
        try:
            with admin.connect() as conn:
                for name in created:
                    conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
                    logger.info("dropped scratch database %s", name)
        finally:
            admin.dispose()


# -------------------------------------------------------------------- measurements


def _timed(target: Target, batches: Sequence[Sequence[Pair]]) -> float:
    t0 = time.perf_counter()
    for b in batches:
        target.write(b)
    return time.perf_counter() - t0


def _chunks(pairs: Sequence[Pair], size: int) -> list[Sequence[Pair]]:
    return [pairs[i:i + size] for i in range(0, len(pairs), size)]


@dataclass
class Throughput:
    """Best-of-3 actions per second of the store and the baseline."""

    label: str
    store: float
    baseline: float

    @property
    def ratio(self) -> float:
        return self.baseline / self.store


def throughput(backend: Backend, label: str, n: int, batch: int, seed: int) -> Throughput:
    """Write ``n`` actions ``batch`` per transaction; the best of 3 fresh runs each."""
    best_store = best_base = 0.0
    for r in range(REPEATS):
        src = ActionSource(seed)
        warm, pairs = src.take(WARMUP), src.take(n)
        tag = f"b{batch}-r{r}"
        store, base = backend.store(tag, WARMUP + n), backend.baseline(tag)
        try:
            store.write(warm)
            base.write(warm)
            rate_store = n / _timed(store, _chunks(pairs, batch))
            rate_base = n / _timed(base, _chunks(pairs, batch))
        finally:
            store.close()
            base.close()
        logger.info("%s, run %d: %.0f actions/s (baseline %.0f rows/s)",
                    label, r + 1, rate_store, rate_base)
        best_store, best_base = max(best_store, rate_store), max(best_base, rate_base)
    return Throughput(label, best_store, best_base)


@dataclass
class Checkpoint:
    """Median wall time (s) of one single-action transaction after ``earlier`` actions."""

    earlier: int
    store: float
    baseline: float


@dataclass
class LargeResult:
    """Cost per action as the scene grows, and its size afterwards."""

    checkpoints: list[Checkpoint] = field(default_factory=list)
    n_actions: int = 0
    fill_rate: float = 0.0
    fill_rate_baseline: float = 0.0
    bytes_per_action: float = 0.0
    bytes_per_row: float = 0.0
    tables: list[tuple[str, int]] = field(default_factory=list)


def _fill(store: StoreTarget, base: BaselineTarget, src: ActionSource, until: int,
          clock: list[float]) -> None:
    """Write batches of :data:`FILL_BATCH` into both until ``until`` actions are in each."""
    last_log = time.perf_counter()
    while store.done < until:
        pairs = src.take(min(FILL_BATCH, until - store.done))
        clock[0] += _timed(store, [pairs])
        clock[1] += _timed(base, [pairs])
        clock[2] += len(pairs)
        now = time.perf_counter()
        if now - last_log > 10.0 or store.done == until:
            logger.info("fill: %d / %d actions (%.0f actions/s, baseline %.0f rows/s)",
                        store.done, until, clock[2] / clock[0], clock[2] / clock[1])
            last_log = now


def _sqlite_size(path: Path) -> int:
    """Bytes of a SQLite database after ``PRAGMA wal_checkpoint(TRUNCATE)`` (file plus -wal)."""
    conn = sqlite3.connect(path, isolation_level=None)
    try:
        conn.execute("PRAGMA wal_checkpoint(TRUNCATE)").fetchall()
    finally:
        conn.close()
    wal = Path(f"{path}-wal")
    return path.stat().st_size + (wal.stat().st_size if wal.exists() else 0)


def _sqlite_tables(path: Path) -> list[tuple[str, int]]:
    """Bytes per table and index (``dbstat``), largest first; empty when dbstat is missing."""
    conn = sqlite3.connect(path, isolation_level=None)
    try:
        return [(str(n), int(b)) for n, b in conn.execute(
            "SELECT name, SUM(pgsize) FROM dbstat GROUP BY name ORDER BY 2 DESC")]
    except sqlite3.OperationalError:
        return []
    finally:
        conn.close()


def large_memory(folder: Path, checkpoints: Sequence[int], probes: int, seed: int) -> LargeResult:
    """Fill one SQLite scene (and one baseline table) and time single actions at checkpoints."""
    store_path, base_path = folder / "store-large.db", folder / "base-large.db"
    n_total = checkpoints[-1] + probes * len(checkpoints)
    store = StoreTarget(f"sqlite:///{store_path}", "bench-large", n_total)
    base = BaselineTarget(make_engine(f"sqlite:///{base_path}"), "rows")
    src = ActionSource(seed)
    out = LargeResult()
    clock = [0.0, 0.0, 0]
    try:
        for c in checkpoints:
            _fill(store, base, src, c, clock)
            t_store, t_base = [], []
            for pair in src.take(probes):
                t_store.append(_timed(store, [[pair]]))
                t_base.append(_timed(base, [[pair]]))
            cp = Checkpoint(c, statistics.median(t_store), statistics.median(t_base))
            out.checkpoints.append(cp)
            logger.info("after %d actions: %.2f ms per action (baseline %.2f ms per row)",
                        c, 1e3 * cp.store, 1e3 * cp.baseline)
        out.n_actions = store.done
    finally:
        store.close()
        base.engine.dispose()
    out.fill_rate, out.fill_rate_baseline = clock[2] / clock[0], clock[2] / clock[1]
    out.bytes_per_action = _sqlite_size(store_path) / out.n_actions
    out.bytes_per_row = _sqlite_size(base_path) / out.n_actions
    out.tables = _sqlite_tables(store_path)
    return out


@dataclass
class PgSize:
    """PostgreSQL: growth of ``pg_database_size`` per action over a batched fill."""

    n_actions: int
    bytes_per_action: float
    bytes_per_row: float
    fill: Throughput


def _pg_size(engine: Engine) -> int:
    with engine.connect() as conn:
        return int(conn.execute(text("SELECT pg_database_size(current_database())")).scalar_one())


def postgres_size(store_url: str, base_url: str, n: int, batch: int, seed: int) -> PgSize:
    """Fill a fresh PostgreSQL scene and baseline table with ``n`` actions, ``batch`` per commit."""
    store = StoreTarget(store_url, "bench-size", n)
    base = BaselineTarget(make_engine(base_url), "rows")
    try:
        s0, b0 = _pg_size(store.memory.engine), _pg_size(base.engine)
        src = ActionSource(seed)
        t_store = t_base = 0.0
        while store.done < n:
            pairs = src.take(min(batch, n - store.done))
            t_store += _timed(store, [pairs])
            t_base += _timed(base, [pairs])
        s1, b1 = _pg_size(store.memory.engine), _pg_size(base.engine)
    finally:
        store.close()
        base.engine.dispose()
    return PgSize(n, (s1 - s0) / n, (b1 - b0) / n,
                  Throughput(f"PostgreSQL, fill of {n} actions, {batch} per learn",
                             n / t_store, n / t_base))


@dataclass
class EndToEnd:
    """``replay`` of the tracking protocol's logs: wall times (s, best of 3)."""

    n_actions: int
    extraction: float
    replay: dict[int, float]
    baseline: dict[int, float]


def end_to_end(folder: Path, batches: Sequence[int], seed: int) -> EndToEnd:
    """Replay the tracking protocol's CSV logs into fresh SQLite files."""
    from integration.cli.analysis_commands import write_protocol_recordings
    from integration.experiment import PROTOCOLS, protocol_scene
    from integration.replay import plan_recordings, replay
    from knowledge.pipeline.presets import get_preset
    from knowledge.rotation.classifier import RotationClassifier

    protocol = PROTOCOLS["tracking"](seed)
    scene = protocol_scene(protocol)
    paths = [str(p) for p in write_protocol_recordings(protocol, folder / "logs")]
    preset = get_preset("default")
    model = RotationClassifier.load_packaged(preset.rotation_model)

    t_plan, pairs = np.inf, []
    for r in range(REPEATS):
        with WorkingMemory(f"sqlite:///{folder / f'plan-{r}.db'}") as memory:
            t0 = time.perf_counter()
            planned, _ = plan_recordings(paths, scene, preset, model, memory)
            t_plan = min(t_plan, time.perf_counter() - t0)
    pairs = sorted(((a.record, a.trajectory) for pr in planned for a in pr.actions),
                   key=lambda p: p[0].t_start)
    n = len(pairs)
    t_replay: dict[int, float] = {}
    t_base: dict[int, float] = {}
    for b in batches:
        t_replay[b] = t_base[b] = np.inf
        for r in range(REPEATS):
            with WorkingMemory(f"sqlite:///{folder / f'e2e-b{b}-r{r}.db'}") as memory:
                t0 = time.perf_counter()
                summary = replay(paths, scene, preset, model, memory, batch_size=b)
                t_replay[b] = min(t_replay[b], time.perf_counter() - t0)
                assert len(summary.learned) == n, (len(summary.learned), n)
            base = BaselineTarget(make_engine(f"sqlite:///{folder / f'e2e-base-b{b}-r{r}.db'}"),
                                  "rows")
            try:
                t_base[b] = min(t_base[b], _timed(base, _chunks(pairs, b)))
            finally:
                base.engine.dispose()
        logger.info("end to end, batch %d: %.0f actions/s", b, n / t_replay[b])
    return EndToEnd(n, t_plan, t_replay, t_base)


# ------------------------------------------------------------------------- report


def _check_pragmas(folder: Path) -> str:
    """The SQLite settings the engine applies (checked on a scratch file)."""
    engine = make_engine(f"sqlite:///{folder / 'pragmas.db'}")
    try:
        with engine.connect() as conn:
            journal = conn.exec_driver_sql("PRAGMA journal_mode").scalar()
            sync = {0: "OFF", 1: "NORMAL", 2: "FULL", 3: "EXTRA"}[
                int(conn.exec_driver_sql("PRAGMA synchronous").scalar())]
        return f"journal_mode={journal}, synchronous={sync}, BEGIN IMMEDIATE"
    finally:
        engine.dispose()


def _met(ok: bool) -> str:
    return "yes" if ok else "**no**"


def _size(b: float) -> str:
    return f"{b / 1024:.2f} KiB"


def report(rows: list[tuple[str, str, str, str, str, str]]) -> str:
    """The summary table as Markdown."""
    lines = ["| figure | Working Memory | baseline (bare insert) | ratio WM/baseline | goal | met? |",
             "|---|---|---|---|---|---|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="small sizes for a fast check (checkpoints 10, 100, 2000)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the synthetic actions")
    ap.add_argument("--batch", type=int, default=100, help="actions per learn call when batched")
    ap.add_argument("--large", type=int, default=100_000,
                    help="earlier actions at the last checkpoint (default 100000)")
    ap.add_argument("--probes", type=int, default=None,
                    help="single-action learn calls timed at each checkpoint (default 200)")
    ap.add_argument("--postgres", metavar="URL", default=None,
                    help=f"PostgreSQL server to measure on (default ${POSTGRES_ENV}, else skipped)")
    ap.add_argument("--pg-fill", type=int, default=None,
                    help="actions of the PostgreSQL size fill (default 10000)")
    ap.add_argument("--no-e2e", action="store_true", help="skip the end-to-end replay")
    ap.add_argument("--markdown", metavar="FILE", help="also write the summary table here")
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, stream=sys.stderr,
                        format="%(asctime)s %(name)s: %(message)s", datefmt="%H:%M:%S")
    for name in ("working_memory", "alembic", "integration", "knowledge"):
        logging.getLogger(name).setLevel(logging.WARNING)

    n_single, n_batched = (50, 500) if args.quick else (200, 2000)
    checkpoints = [10, 100, 2000] if args.quick else [10, 1000, args.large]
    probes = args.probes or (50 if args.quick else 200)
    pg_fill = args.pg_fill or (1000 if args.quick else 10_000)
    pg_url = args.postgres or os.environ.get(POSTGRES_ENV, "").strip() or None
    t_start = time.perf_counter()

    with tempfile.TemporaryDirectory(prefix="bench_replay_") as tmp:
        folder = Path(tmp)
        print(f"SQLite engine: {_check_pragmas(folder)}; seed {args.seed}; batch {args.batch}")
        sqlite = SQLiteBackend(folder)
        tp = [throughput(sqlite, "SQLite, 1 action per learn (1 commit each)", n_single, 1,
                         args.seed),
              throughput(sqlite, f"SQLite, {args.batch} actions per learn (1 commit per batch)",
                         n_batched, args.batch, args.seed)]
        pg_size = None
        if pg_url:
            with scratch_postgres(pg_url) as new_db:
                pg = PostgresBackend(new_db("store"), new_db("base"))
                try:
                    tp.append(throughput(pg, "PostgreSQL, 1 action per learn (1 commit each)",
                                         n_single, 1, args.seed))
                    tp.append(throughput(pg, f"PostgreSQL, {args.batch} actions per learn "
                                         "(1 commit per batch)", n_batched, args.batch, args.seed))
                finally:
                    pg.base_engine.dispose()
                pg_size = postgres_size(new_db("size"), new_db("sizebase"), pg_fill, args.batch,
                                        args.seed)
        else:
            logger.info("no PostgreSQL (give --postgres URL or set $%s): skipped", POSTGRES_ENV)
        large = large_memory(folder, checkpoints, probes, args.seed)
        e2e = None if args.no_e2e else end_to_end(folder, [1, args.batch], args.seed)

    rows: list[tuple[str, str, str, str, str, str]] = []
    for i, t in enumerate(tp):
        goal = met = ""
        if t.label.startswith("SQLite") and i == 1:
            goal, met = ">= 500 actions/s", _met(t.store >= 500)
        rows.append((t.label, f"{t.store:,.0f} actions/s", f"{t.baseline:,.0f} rows/s",
                     f"{t.ratio:.1f}x", goal, met))
    first = large.checkpoints[0]
    for cp in large.checkpoints:
        rel, rel_b = cp.store / first.store, cp.baseline / first.baseline
        goal = met = ""
        if cp is large.checkpoints[-1]:
            goal, met = "<= 1.5x of after 10", _met(rel <= 1.5)
        rows.append((f"SQLite, one action (1 commit) after {cp.earlier:,} earlier, median of {probes}",
                     f"{1e3 * cp.store:.2f} ms ({rel:.2f}x of after {first.earlier})",
                     f"{1e3 * cp.baseline:.2f} ms ({rel_b:.2f}x)", f"{cp.store / cp.baseline:.1f}x",
                     goal, met))
    rows.append((f"SQLite, fill in batches of {FILL_BATCH} (to {large.n_actions:,} actions)",
                 f"{large.fill_rate:,.0f} actions/s", f"{large.fill_rate_baseline:,.0f} rows/s",
                 f"{large.fill_rate_baseline / large.fill_rate:.1f}x", "", ""))
    rows.append((f"SQLite, database size per action ({large.n_actions:,} actions)",
                 _size(large.bytes_per_action), _size(large.bytes_per_row),
                 f"{large.bytes_per_action / large.bytes_per_row:.1f}x", "", ""))
    if pg_size is not None:
        f = pg_size.fill
        rows.append((f.label, f"{f.store:,.0f} actions/s", f"{f.baseline:,.0f} rows/s",
                     f"{f.ratio:.1f}x", "", ""))
        rows.append((f"PostgreSQL, growth of pg_database_size per action ({pg_size.n_actions:,})",
                     _size(pg_size.bytes_per_action), _size(pg_size.bytes_per_row),
                     f"{pg_size.bytes_per_action / pg_size.bytes_per_row:.1f}x", "", ""))
    if e2e is not None:
        n = e2e.n_actions
        for b, t in e2e.replay.items():
            rows.append((f"SQLite, end-to-end replay of the tracking logs ({n} actions), batch {b}",
                         f"{n / t:,.0f} actions/s ({1e3 * t:.0f} ms; extraction "
                         f"{100 * e2e.extraction / t:.0f}%)",
                         f"{n / e2e.baseline[b]:,.0f} rows/s", f"{t / e2e.baseline[b]:.1f}x", "", ""))
        rows.append(("of which reading + segmentation + extraction + classification",
                     f"{1e3 * e2e.extraction:.0f} ms ({n / e2e.extraction:,.0f} actions/s)",
                     "", "", "", ""))
    out = report(rows)
    print(out)
    if large.tables:
        total = sum(b for _, b in large.tables)
        print(f"\nSQLite file after {large.n_actions:,} actions, by table/index (dbstat): " + ", ".join(
            f"{name} {100 * b / total:.0f}% ({b / large.n_actions:,.0f} B/action)"
            for name, b in large.tables[:6]))
    print(f"\nthroughputs: best of {REPEATS} runs into fresh databases (after {WARMUP} untimed "
          f"actions); costs: medians, store and baseline calls interleaved; "
          f"total {time.perf_counter() - t_start:.0f} s")
    if args.markdown:
        Path(args.markdown).write_text(out + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
