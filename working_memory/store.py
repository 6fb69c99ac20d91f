"""The Working Memory: a scene's explored knowledge, persistent and learned action by action.

:class:`WorkingMemory` connects the learning core (:class:`knowledge.maps.scene_knowledge.SceneKnowledge`)
to the database (:mod:`working_memory.models`):

* **One transaction per learning step.** :meth:`WorkingMemory.learn` writes a
  batch of actions (one action by default) in a single transaction: the action
  rows, the changed Location Areas, map edges and Object Containers, the
  revisions and the recordings' progress. An error, a crash or a kill before
  the commit leaves the store exactly as it was before the batch.
* **Concurrent writers.** The transaction starts by locking the scene's row
  (``SELECT ... FOR UPDATE`` on PostgreSQL; SQLite's ``BEGIN IMMEDIATE`` takes
  the database's write lock), so writers into one scene are serialised and no
  update is lost. A process keeps the scene's knowledge in memory between
  transactions and reloads it only when another writer has moved the scene's
  head revision meanwhile.
* **Incremental.** Only the rows an action touches are read and written, so
  the cost of an action does not grow with the number of earlier actions.
* **Revisions** are append-only; the map as of any revision is rebuilt from
  their change records (:mod:`knowledge.maps.revisions`). :meth:`WorkingMemory.diff`
  compares two of them, :meth:`WorkingMemory.revert` makes the head equal to
  an earlier one as a new revision (``docs/revisions.md``).
* **Surprises and hypotheses.** Each learned action's surprise events are
  rows of their own, and every hypothesis they open is a row kept in its
  current status (:meth:`WorkingMemory.surprises`, :meth:`WorkingMemory.hypotheses`).
* **Idempotent replay.** A recording is identified by its content digest;
  each action of a recording has an index, and a recording's ``actions_done``
  says how far it got, so replaying it again adds nothing and an interrupted
  replay resumes. A live stream is a recording whose number of actions is not
  known until :meth:`WorkingMemory.finish_recording`.
* **Riding out a lost connection.** Every transaction (and every read) that
  fails because the database connection was lost -- a server restart, a
  network outage -- is run again from the start, a few times with exponential
  backoff (``connection_attempts``, ``retry_delay_s``), each retry logged as a
  warning. This is safe: the server rolled the failed transaction back, the
  process's cached knowledge is discarded with it and re-read from the store,
  and every write is idempotent (one that was lost while committing and did
  commit is recognised and skipped). When the attempts are used up, or the
  disk is full, a :class:`working_memory.engine.StoreError` says so in one line
  and what to do; the store is left as the last committed transaction made it.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from typing import TYPE_CHECKING, Any, TypeVar

import networkx as nx
import numpy as np
from sqlalchemy import Engine, Select, func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from atlas import Atlas, default_atlas
from knowledge.areas.geometry import LocationArea
from knowledge.errors import ConfigurationError, UnknownNameError
from knowledge.formatting import plural
from knowledge.maps.functionality_map import map_from_state, with_map_attributes
from knowledge.maps.object_container import ObjectContainer
from knowledge.maps.revisions import map_as_of
from knowledge.pipeline.presets import get_preset
from knowledge.records.action import ActionRecord
from knowledge.records.scene import Scene
from knowledge.trajectories.trajectory import Trajectory
from working_memory.engine import (
    DatabaseUnavailableError,
    StoreError,
    database_exists,
    open_database,
    reading,
    resolve_url,
)
from working_memory.history import (
    RevisionRow,
    cause_of,
    check_target,
    diff_maps,
    effective_steps,
    is_empty,
    relearn,
    revert_changes,
)
from working_memory.models import (
    Action,
    AreaRow,
    EdgeRow,
    HypothesisRow,
    Recording,
    Revision,
    SceneObject,
    Surface,
    SurpriseRow,
    decode_trajectory,
)
from working_memory.models import Scene as SceneRow
from working_memory.transfer import (
    class_records,
    robot_base_record,
    stored_scene,
    transfer_params,
    write_transferred,
)
from working_memory.writer import (
    RECORD_COLUMNS,
    BatchWriter,
    SceneRows,
    rewrite_scene,
    stored_record,
)

if TYPE_CHECKING:
    from knowledge.maps.handling_prior import HandlingPrior
    from knowledge.maps.scene_knowledge import SceneKnowledge
    from knowledge.pipeline.presets import Preset
    from knowledge.transfer.class_knowledge import ClassEvidence
    from knowledge.transfer.params import TransferParams
    from knowledge.transfer.scene_transfer import TransferResult
    from knowledge.transfer.surface_matching import SurfaceMatch
    from working_memory.query import PlannerAnswer

logger = logging.getLogger(__name__)

T = TypeVar("T")


@dataclass(frozen=True)
class RecordingStatus:
    """How far a recording has been learned.

    Attributes
    ----------
    id : int
        Row id.
    digest : str
        SHA-256 (hex) of the recording's content.
    source : str
    n_actions : int or None
        Actions the recording holds, once known.
    actions_done : int
        Actions already learned (its actions ``0 .. actions_done - 1``).
    complete : bool
    """

    id: int
    digest: str
    source: str
    n_actions: int | None
    actions_done: int
    complete: bool


@dataclass(frozen=True)
class ObservedAction:
    """One classified action to learn, with where it came from.

    Attributes
    ----------
    recording_id : int
        From :meth:`WorkingMemory.add_recording`.
    index : int
        Position of the action within its recording (0-based, in time order).
    record : ActionRecord
        Classified; areas and acceleration class are assigned by the memory.
    trajectory : Trajectory
        The object's trajectory during the action, kept for re-learning.
    """

    recording_id: int
    index: int
    record: ActionRecord
    trajectory: Trajectory


@dataclass(frozen=True)
class LearnedAction:
    """The result of learning one :class:`ObservedAction`.

    Attributes
    ----------
    record : ActionRecord
        With areas, acceleration class and ``revision`` set.
    skipped : bool
        The action was already in memory (nothing was written for it).
    """

    record: ActionRecord
    skipped: bool = False


@dataclass
class _Cached:
    """A scene's knowledge and row keys as of head revision ``revision`` of scene row ``scene_id``."""

    knowledge: SceneKnowledge
    rows: SceneRows
    revision: int
    scene_id: int


def _now() -> datetime:
    return datetime.now(timezone.utc)


def _json_floats(values: Sequence[float] | None) -> list[float | None] | None:
    """Floats for a JSON column: a non-finite value (an unbounded surface's ``inf`` size) is null.

    JSON has no infinity: PostgreSQL refuses it and ``show --format json`` could not write it.
    """
    if values is None:
        return None
    return [None if v is None or not math.isfinite(float(v)) else float(v) for v in values]


class WorkingMemory:
    """The persistent knowledge of scenes.

    Parameters
    ----------
    url : str, optional
        SQLAlchemy URL; default ``$KNOWLEDGE_DB`` or ``sqlite:///knowledge.db``.
    atlas : Atlas, optional
        A-priori classes for registering objects (default: the packaged Atlas
        plus ``$KNOWLEDGE_ATLAS_PATH``).
    upgrade : bool
        Upgrade an older database schema on opening (else fail saying how).
    create : bool
        Create the database when it does not exist. ``False`` makes a missing
        (or empty) SQLite file an error (for commands that only read: a
        mistyped ``--db`` must not leave an empty memory behind).
    engine : sqlalchemy.Engine, optional
        An engine of a database at the schema head, used instead of ``url``.
    connection_attempts : int
        How often a transaction (or a read) is tried when the database
        connection is lost (1: not retried).
    retry_delay_s : float
        Pause before the first retry; it doubles before each further one (the
        defaults wait 0.2, 0.4, 0.8 and 1.6 s: a server restart of about 3 s
        is ridden out).

    Raises
    ------
    ConfigurationError
        ``connection_attempts`` below 1 or a negative ``retry_delay_s``.
    StoreError
        The database cannot be opened (see :func:`working_memory.engine.open_database`).

    Examples
    --------
    >>> memory = WorkingMemory("sqlite:///kitchen.db")      # doctest: +SKIP
    >>> memory.create_scene(scene)                          # doctest: +SKIP
    >>> G = memory.functionality_map("kitchen-1")           # doctest: +SKIP
    """

    def __init__(self, url: str | None = None, *, atlas: Atlas | None = None, upgrade: bool = True,
                 create: bool = True, engine: Engine | None = None, connection_attempts: int = 5,
                 retry_delay_s: float = 0.2):
        if int(connection_attempts) < 1:
            raise ConfigurationError(f"connection_attempts must be >= 1, got {connection_attempts}")
        if not retry_delay_s >= 0:
            raise ConfigurationError(f"retry_delay_s must be >= 0, got {retry_delay_s}")
        self.connection_attempts = int(connection_attempts)
        self.retry_delay_s = float(retry_delay_s)
        if engine is None and not create and not database_exists(url):
            raise StoreError(f"no Working Memory at {resolve_url(url)}: nothing has been learned "
                             f"there (check --db or $KNOWLEDGE_DB)")
        self.engine = engine if engine is not None else open_database(url, upgrade=upgrade)
        self._reader = reading(self.engine)  # sessions that only read never wait for writers
        self.atlas = atlas if atlas is not None else default_atlas()
        self._cache: dict[str, _Cached] = {}

    def close(self) -> None:
        """Release the database connections."""
        self.engine.dispose()

    def __enter__(self) -> WorkingMemory:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------- connection
    def _retrying(self, work: Callable[[], T]) -> T:
        """``work()``, run again from the start while the database connection is being lost.

        Up to :attr:`connection_attempts` tries, pausing :attr:`retry_delay_s`,
        then twice as long before each further one; a warning is logged for
        each retry. ``work`` must open its own session (and transaction) and
        be safe to repeat: a transaction whose connection was lost was rolled
        back by the server, or, lost while committing, is written whole or not
        at all, and every write of the memory is idempotent.

        Raises
        ------
        DatabaseUnavailableError
            The connection was lost on every attempt (one line: what happened,
            whether anything was written, what to do).
        """
        delay = self.retry_delay_s
        started = time.monotonic()
        maybe_committed = False
        for attempt in range(1, self.connection_attempts + 1):
            try:
                return work()
            except DatabaseUnavailableError as exc:
                maybe_committed = maybe_committed or exc.at_commit
                if attempt < self.connection_attempts:
                    logger.warning("the database connection was lost (%s); trying again in %.1f s "
                                   "(attempt %d of %d)", exc.reason, delay, attempt + 1,
                                   self.connection_attempts)
                    time.sleep(delay)
                    delay *= 2
                    continue
                if self.connection_attempts == 1:
                    raise
                written = ("a transaction lost while committing was written whole or not at all"
                           if maybe_committed else "nothing of the interrupted transaction was "
                                                   "written")
                raise DatabaseUnavailableError(
                    f"the connection to the database "
                    f"{self.engine.url.render_as_string(hide_password=True)} was lost "
                    f"{attempt} times in a row over {time.monotonic() - started:.1f} s (last: "
                    f"{exc.reason}); {written}; check the server and run the same command again "
                    f"to resume", reason=exc.reason, at_commit=maybe_committed) from exc
        raise AssertionError("unreachable")  # pragma: no cover

    # ----------------------------------------------------------------- scenes
    def _scene_row(self, s: Session, name: str, *, lock: bool = False) -> SceneRow:
        """The scene's row; with ``lock``, locked for this transaction.

        The lock is ``SELECT ... FOR UPDATE`` on PostgreSQL (writers of one
        scene queue there); SQLite has no row locks and needs none, every
        transaction having taken the database's write lock (``BEGIN IMMEDIATE``).
        """
        q = select(SceneRow).where(SceneRow.name == name)
        if lock:
            q = q.with_for_update().execution_options(populate_existing=True)
        row = s.execute(q).scalar_one_or_none()
        if row is None:
            known = s.execute(select(SceneRow.name).order_by(SceneRow.name)).scalars().all()
            raise UnknownNameError(f"no scene {name!r} in the Working Memory; known: "
                                   f"{', '.join(known) or 'none'}")
        return row

    def scene_names(self) -> list[str]:
        """Names of the scenes in memory, sorted."""
        def read() -> list[str]:
            with Session(self._reader) as s:
                return list(s.execute(select(SceneRow.name).order_by(SceneRow.name)).scalars())

        return self._retrying(read)

    def create_scene(self, scene: Scene, preset: str = "default") -> dict[str, Any]:
        """Create a scene (its surfaces and robot base too), or check that the existing one matches.

        An existing scene keeps what it was created with: its surfaces, gravity and
        robot base are not taken over from ``scene`` (only new objects are registered).

        Parameters
        ----------
        scene : Scene
        preset : str
            The preset its knowledge is learned with; a scene keeps one preset.

        Returns
        -------
        dict
            :meth:`scene_info` of the scene.

        Raises
        ------
        ConfigurationError
            The scene exists with another preset.
        """
        get_preset(preset)
        self._retrying(lambda: self._create_scene_row(scene, preset))
        if any(n not in self._registered_names(scene.name) for n in scene.objects):
            self.register_objects(scene)
        return self.scene_info(scene.name)

    def _create_scene_row(self, scene: Scene, preset: str) -> None:
        """The scene's row and surfaces (one transaction), unless the scene exists with ``preset``."""
        for attempt in range(2):
            try:
                with Session(self.engine) as s, s.begin():
                    row = s.execute(select(SceneRow).where(SceneRow.name == scene.name)) \
                        .scalar_one_or_none()
                    if row is None:
                        row = SceneRow(name=scene.name, gravity=[float(v) for v in scene.gravity],
                                       robot_base=robot_base_record(scene),
                                       preset=preset, revision=0, n_actions=0, state={})
                        s.add(row)
                        s.flush()
                        for surf in scene.surfaces:
                            s.add(Surface(scene_id=row.id, **surf.to_dict()))  # inf size -> null
                        logger.info("created scene %s (preset %s)", scene.name, preset)
                    elif row.preset != preset:
                        raise ConfigurationError(
                            f"scene {scene.name!r} is learned with preset {row.preset!r}; "
                            f"use --preset {row.preset} (or another scene name) instead of {preset!r}")
                return
            except IntegrityError:  # another process created it meanwhile
                if attempt:
                    raise

    def _registered_names(self, scene: str) -> set[str]:
        def read() -> set[str]:
            with Session(self._reader) as s:
                row = self._scene_row(s, scene)
                return set(s.execute(select(SceneObject.name)
                                     .where(SceneObject.scene_id == row.id,
                                            SceneObject.active.is_(True))).scalars())

        return self._retrying(read)

    def scene_info(self, name: str) -> dict[str, Any]:
        """``name``, ``preset``, ``revision``, ``actions``, ``objects``, ``areas``, ``recordings``."""
        def read() -> dict[str, Any]:
            with Session(self._reader) as s:
                row = self._scene_row(s, name)
                n_obj = s.scalar(select(func.count()).select_from(SceneObject)
                                 .where(SceneObject.scene_id == row.id,
                                        SceneObject.active.is_(True)))
                n_areas = s.scalar(select(func.count()).select_from(AreaRow)
                                   .where(AreaRow.scene_id == row.id, AreaRow.active.is_(True)))
                n_rec = s.scalar(select(func.count()).select_from(Recording)
                                 .where(Recording.scene_id == row.id))
                return {"scene": row.name, "preset": row.preset, "revision": int(row.revision),
                        "actions": int(row.n_actions), "objects": int(n_obj),
                        "areas": int(n_areas), "recordings": int(n_rec)}

        return self._retrying(read)

    # ------------------------------------------------------------- recordings
    @staticmethod
    def _status(r: Recording) -> RecordingStatus:
        return RecordingStatus(int(r.id), r.digest, r.source, r.n_actions, int(r.actions_done),
                               bool(r.complete))

    def recording(self, scene: str, digest: str) -> RecordingStatus | None:
        """The status of the recording with this content digest in ``scene``, if any.

        ``None`` also when the scene does not exist yet.
        """
        def read() -> RecordingStatus | None:
            with Session(self._reader) as s:
                row = s.execute(select(SceneRow).where(SceneRow.name == scene)).scalar_one_or_none()
                if row is None:
                    return None
                r = s.execute(select(Recording).where(Recording.scene_id == row.id,
                                                      Recording.digest == digest)).scalar_one_or_none()
                return None if r is None else self._status(r)

        return self._retrying(read)

    def add_recording(self, scene: str, digest: str, *, source: str, format: str,
                      n_actions: int | None = None, t_start: float | None = None,
                      t_end: float | None = None) -> RecordingStatus:
        """Register a recording (or return the one with the same digest).

        Parameters
        ----------
        scene, digest, source, format : str
            ``digest``: SHA-256 (hex) of the content, or any id unique in the
            scene for a live stream.
        n_actions : int, optional
            The actions the recording holds. A recording without actions is
            complete at once. ``None``: a stream (the live monitor), learned
            as its actions come and complete only once
            :meth:`finish_recording` says how many there were.
        t_start, t_end : float, optional
            Its time span, seconds (recording clock).

        Raises
        ------
        ConfigurationError
            A negative ``n_actions``, or another number than when the
            recording was first registered.
        """
        if n_actions is not None and int(n_actions) < 0:
            raise ConfigurationError(f"recording {source}: n_actions must be >= 0, got {n_actions}")
        return self._retrying(lambda: self._add_recording(
            scene, digest, source=source, format=format, n_actions=n_actions, t_start=t_start,
            t_end=t_end))

    def _add_recording(self, scene: str, digest: str, *, source: str, format: str,
                       n_actions: int | None, t_start: float | None,
                       t_end: float | None) -> RecordingStatus:
        """One try of :meth:`add_recording` (one transaction)."""
        for attempt in range(2):
            try:
                with Session(self.engine) as s, s.begin():
                    row = self._scene_row(s, scene)
                    r = s.execute(select(Recording).where(Recording.scene_id == row.id,
                                                          Recording.digest == digest)).scalar_one_or_none()
                    if r is None:
                        r = Recording(scene_id=row.id, digest=digest, source=str(source),
                                      format=format,
                                      n_actions=None if n_actions is None else int(n_actions),
                                      actions_done=0, complete=n_actions == 0, t_start=t_start,
                                      t_end=t_end, completed_at=_now() if n_actions == 0 else None)
                        s.add(r)
                        s.flush()
                    elif n_actions is not None and r.n_actions is not None \
                            and r.n_actions != n_actions:
                        raise ConfigurationError(
                            f"recording {source}: {n_actions} actions found now, but "
                            f"{r.n_actions} when it was first replayed into scene {scene!r} "
                            f"(was the preset or the scene file changed?)")
                    return self._status(r)
            except IntegrityError:
                if attempt:
                    raise
        raise AssertionError("unreachable")

    def finish_recording(self, scene: str, recording_id: int, n_actions: int) -> RecordingStatus:
        """Say how many actions a stream (``add_recording(n_actions=None)``) held.

        The recording is complete once that many of its actions are learned
        (at once when they are). Saying the same number again changes nothing.

        Raises
        ------
        UnknownNameError
            No such scene, or no recording with that id in it.
        ConfigurationError
            ``n_actions`` is below the actions already learned, or differs
            from the number the recording already has.
        """
        def work() -> RecordingStatus:
            with Session(self.engine) as s, s.begin():
                row = self._scene_row(s, scene, lock=True)
                r = s.get(Recording, int(recording_id))
                if r is None or r.scene_id != row.id:
                    raise UnknownNameError(f"no recording with id {recording_id} in scene {scene!r}")
                n = int(n_actions)
                if r.n_actions is not None and r.n_actions != n:
                    raise ConfigurationError(
                        f"recording {r.source}: n_actions {n} given, but it holds {r.n_actions}")
                if n < r.actions_done:
                    raise ConfigurationError(
                        f"recording {r.source}: n_actions {n} given, but {r.actions_done} of its "
                        f"actions are learned already")
                r.n_actions = n
                if r.actions_done >= n and not r.complete:
                    r.complete = True
                    r.completed_at = _now()
                s.flush()
                return self._status(r)

        return self._retrying(work)

    # -------------------------------------------------------------- knowledge
    def _stored_parts(self, s: Session, row: SceneRow) -> dict[str, Any]:
        """The scene's knowledge as stored: area records (id order), containers, edges, counters."""
        state = dict(row.state or {})
        area_rows = s.execute(select(AreaRow.label, AreaRow.data).where(
            AreaRow.scene_id == row.id, AreaRow.active.is_(True))).all()
        containers = [c for (c,) in s.execute(select(SceneObject.container).where(
            SceneObject.scene_id == row.id, SceneObject.active.is_(True))
            .order_by(SceneObject.id))]
        edges = [d for (d,) in s.execute(select(EdgeRow.data).where(
            EdgeRow.scene_id == row.id).order_by(EdgeRow.id))]
        return {"state": state, "containers": containers, "edges": edges,
                "areas": [dict(data) for _, data in
                          sorted(area_rows, key=lambda r: int(r[0][len("LA"):]))]}

    def _load(self, s: Session, row: SceneRow) -> SceneKnowledge:
        """The scene's learning core rebuilt from the store (what a writer learns into)."""
        # The learner (its online estimators are scikit-learn estimators) is imported
        # where it is needed: reading a map (``show``) does not pay for it.
        from knowledge.maps.scene_knowledge import SceneKnowledge

        parts = self._stored_parts(s, row)
        state = parts["state"]
        areas_state = None
        if "areas" in state:
            areas_state = {**state["areas"], "areas": parts["areas"]}
        return SceneKnowledge.from_state(
            row.name, get_preset(row.preset), areas_state=areas_state,
            acceleration_state=state.get("acceleration"), containers=parts["containers"],
            edges=parts["edges"], n_actions=int(row.n_actions),
            unassigned_actions=int(state.get("unassigned_actions", 0)),
            aliases=state.get("aliases"), surprise_state=state.get("surprise"))

    def _read_map(self, s: Session, row: SceneRow) -> nx.MultiDiGraph:
        """The current map read from the stored parts, without rebuilding the learner.

        Equal to ``self._load(s, row).functionality_map(revision=row.revision)``
        (a test holds them together).
        """
        parts = self._stored_parts(s, row)
        areas = [LocationArea.from_dict(a) for a in parts["areas"]] if "areas" in parts["state"] else []
        G = map_from_state(row.name, areas, parts["edges"], n_actions=int(row.n_actions),
                           unassigned_actions=int(parts["state"].get("unassigned_actions", 0)))
        return with_map_attributes(G, row.name, int(row.revision),
                                   (ObjectContainer.from_dict(c) for c in parts["containers"]))

    def acceleration_boundaries(self, scene: str) -> tuple[int, list[float]]:
        """The scene's acceleration classes as stored: ``(n_classes, boundaries in m/s²)``.

        ``boundaries`` (ascending, ``n_classes - 1`` of them) is empty before
        the first action. Read from the stored state, without the learner.
        """
        def read() -> tuple[int, list[float]]:
            with Session(self._reader) as s:
                row = self._scene_row(s, scene)
                acc = dict(row.state or {}).get("acceleration") or {}
                n = int(acc.get("n_classes", get_preset(row.preset).acceleration.n_classes))
                return n, [float(b) for b in acc.get("boundaries", [])]

        return self._retrying(read)

    def _cached_for(self, s: Session, row: SceneRow) -> _Cached:
        """The process's copy of the scene if it is current, else a fresh load."""
        cached = self._cache.pop(row.name, None)
        if cached is not None and cached.revision == row.revision and cached.scene_id == row.id:
            return cached
        if cached is not None:
            logger.debug("scene %s moved from revision %d to %d meanwhile: reloading",
                         row.name, cached.revision, row.revision)
        return _Cached(self._load(s, row), SceneRows.load(s, row.id), int(row.revision), int(row.id))

    def knowledge(self, scene: str) -> SceneKnowledge:
        """The scene's knowledge as stored now (a fresh, detached copy)."""
        def read() -> SceneKnowledge:
            with Session(self._reader) as s:
                return self._load(s, self._scene_row(s, scene))

        return self._retrying(read)

    def query(self, scene: str, object: str, *, from_area: str | None = None,
              from_position: Sequence[float] | np.ndarray | None = None,
              to_area: str | None = None) -> PlannerAnswer:
        """How a planner should move ``object`` of ``scene`` (:mod:`working_memory.query`).

        Parameters
        ----------
        scene, object : str
        from_area : str, optional
            Location Area the object starts in.
        from_position : array_like, shape (3,), optional
            Where it stands (m, world frame), instead of ``from_area``: resolved
            to the Location Area it lies in.
        to_area : str, optional
            Narrow the handling (mode, acceleration limit, grasp, pick-up speed) to that edge.

        Returns
        -------
        PlannerAnswer
            Immutable; served warm from the process after the scene's first
            query, reflecting the store as of at most
            :data:`working_memory.query.DEFAULT_MAX_AGE_S` ago.

        Raises
        ------
        UnknownNameError
            Unknown scene, object or area.
        ConfigurationError
            A position in no Location Area, both ``from_area`` and
            ``from_position``, or an object with neither evidence nor an Atlas class.
        """
        service = self.__dict__.get("_queries")
        if service is None:
            from working_memory.query import QueryService

            service = self._queries = QueryService(self)
        return service.query(scene, object, from_area=from_area, from_position=from_position,
                             to_area=to_area)

    def _transaction(self, scene: str, work: Callable[[Session, BatchWriter], T]) -> T:
        """Run ``work(session, writer)`` in one transaction on the locked scene.

        The cached knowledge is handed to ``work`` and mutated by it; it is kept
        for the next transaction only when this one committed. A transaction
        whose database connection was lost is run again from the start (see
        :meth:`_retrying`), on the scene's knowledge as re-read from the store.

        Raises
        ------
        DatabaseUnavailableError
            The connection was lost on every attempt.
        DatabaseFullError
            The disk is full. Nothing of the transaction is written either way.
        """
        return self._retrying(lambda: self._transaction_once(scene, work))

    def _transaction_once(self, scene: str, work: Callable[[Session, BatchWriter], T]) -> T:
        """One try of :meth:`_transaction`."""
        try:
            with Session(self.engine, expire_on_commit=False) as s, s.begin():
                row = self._scene_row(s, scene, lock=True)
                cached = self._cached_for(s, row)
                writer = BatchWriter(row, cached.knowledge, cached.rows)
                result = work(s, writer)
                cached.revision = writer.flush(s)
            self._cache[scene] = cached
            return result
        except BaseException:
            self._cache.pop(scene, None)
            raise

    def _register(self, s: Session, w: BatchWriter, name: str, class_name: str | None,
                  grasp: str | None) -> None:
        from knowledge.pipeline.learning import register_object  # the learner, where it learns

        found, evidence = self._class_prior(s, class_name, grasp, preset=w.scene.preset,
                                            exclude_scene=int(w.scene.id))
        _, prior = register_object(w.k, name, class_name, grasp, lambda c, g: found)
        if evidence is not None and prior is not None:
            w.k.container(name).provenance = CLASS_PROVENANCE
        if evidence is not None:
            reason = (f"{name!r} first seen; priors of class {evidence.class_name!r} (state "
                      f"{evidence.state!r}) pooled from {_pooled_text(evidence)}, weight "
                      f"{prior.weight:g}" if prior else f"{name!r} first seen")
        else:
            reason = f"{name!r} first seen" + (
                f"; priors of Atlas class {prior.class_name!r}, state {prior.state!r}" if prior
                else "")
        w.add_registration(s, name, reason, class_name, grasp,
                           prior=None if prior is None else prior.to_dict(),
                           provenance=w.k.container(name).provenance)

    def _class_prior(self, s: Session, class_name: str | None, grasp: str | None, *,
                     preset: str, exclude_scene: int | None,
                     records: Sequence[tuple[int, str, dict[str, Any]]] | None = None) \
            -> tuple[HandlingPrior | None, ClassEvidence | None]:
        """The prior of a new object of ``class_name``: class knowledge of the other scenes, else the Atlas.

        ``records`` (:func:`~working_memory.transfer.class_records` of the class) are read when not given.
        """
        from knowledge.transfer.class_knowledge import class_prior, pool_containers

        atlas_prior = self.atlas.registration_prior(class_name, grasp)
        if class_name is None:
            return atlas_prior, None
        if records is None:
            records = class_records(s, class_name)
        evidence = pool_containers((name, r) for sid, name, r in records if sid != exclude_scene)
        return class_prior(evidence, class_name, atlas_prior, grasp=grasp,
                           **_class_weighting(preset))

    def class_prior(self, class_name: str | None, grasp: str | None = None, *,
                    scene: str | None = None, preset: str = "default") \
            -> tuple[HandlingPrior | None, ClassEvidence | None]:
        """What a new object of ``class_name`` would be registered with now (class knowledge or Atlas).

        The class's records are kept in the process between calls while no
        scene of the memory has a new revision (nor a scene come or gone):
        each call checks that with one aggregate ``SELECT`` over the scenes'
        rows, and reads the records again when anything moved on.

        Parameters
        ----------
        class_name : str or None
        grasp : str, optional
            The grasp its scene names.
        scene : str, optional
            The scene it would be registered in (left out of the pooling:
            class knowledge is what was learned elsewhere).
        preset : str
            Whose transfer parameters discount the pooled evidence (the
            scene's own when ``scene`` exists).

        Returns
        -------
        prior : HandlingPrior or None
        evidence : ClassEvidence or None
            What the prior was pooled from; ``None``: the Atlas's prior
            (:mod:`knowledge.transfer.class_knowledge`).
        """
        cache: dict[str, tuple[tuple, list]] = self.__dict__.setdefault("_class_records", {})

        def read() -> tuple[HandlingPrior | None, ClassEvidence | None]:
            with Session(self._reader) as s:
                row = None if scene is None else s.execute(
                    select(SceneRow.id, SceneRow.preset).where(SceneRow.name == scene)).first()
                records = None
                if class_name is not None:
                    sc = SceneRow.__table__.c
                    moved = tuple(s.execute(select(func.count(), func.max(sc.id),
                                                   func.sum(sc.revision))).one())
                    held = cache.get(class_name)
                    if held is None or held[0] != moved:
                        held = cache[class_name] = (moved, class_records(s, class_name))
                    records = held[1]
                return self._class_prior(s, class_name, grasp,
                                         preset=row.preset if row is not None else preset,
                                         exclude_scene=None if row is None else int(row.id),
                                         records=records)

        return self._retrying(read)

    def register_objects(self, scene: Scene) -> list[str]:
        """Register the scene file's objects that the memory does not know yet.

        Each gets its Object Container seeded with its Atlas class's priors (one
        ``object_registered`` revision each), so it is answered from the Atlas
        before anything is observed.

        Returns
        -------
        list of str
            The objects registered now.
        """
        def work(s: Session, w: BatchWriter) -> list[str]:
            new = [n for n in scene.objects if n not in w.k.containers]
            for name in new:
                spec = scene.objects[name]
                self._register(s, w, name, spec.class_name, spec.grasp)
            return new

        return self._transaction(scene.name, work)

    # --------------------------------------------------------------- transfer
    @staticmethod
    def _refuse_existing(s: Session, name: str) -> None:
        """Refuse a transfer into a scene the memory already holds (one line)."""
        if s.execute(select(SceneRow.id).where(SceneRow.name == name)).first() is not None:
            raise ConfigurationError(
                f"scene {name!r} is already in the Working Memory: a transfer only seeds a new "
                f"scene (give the target scene file another scene name); nothing was written")

    def transfer(self, source_scene_name: str, target_scene: Scene, *,
                 preset: str | Preset | None = None,
                 params: TransferParams | None = None) -> TransferResult:
        """Seed a new scene's knowledge from a scene in memory, as one transaction and one revision.

        The source's knowledge and stored scene (surfaces, gravity, objects)
        are read, :func:`knowledge.transfer.scene_transfer.transfer_knowledge`
        matches the target's surfaces to the source's and maps the source's
        Location Areas and map edges through the estimated similarity
        transform, and the new scene is written whole: its row and surfaces,
        the seeded Location Areas, map edges, Object Containers and learner
        state (by the writer a revert uses,
        :func:`working_memory.writer.rewrite_scene`), and revision 1 of kind
        ``transferred`` naming the source scene and the source revision read.
        Target objects the transfer seeded nothing for (no source object of
        their class) start, as a replay would register them, from the
        class knowledge of the other scenes, else from the Atlas.

        Parameters
        ----------
        source_scene_name : str
        target_scene : Scene
            The new scene (its name must not be in memory).
        preset : str or Preset, optional
            The new scene's preset (default: the source's).
        params : TransferParams, optional
            Default: the preset's.

        Returns
        -------
        TransferResult
            Its ``knowledge`` is what was written.

        Raises
        ------
        UnknownNameError
            No source scene of that name.
        ConfigurationError
            The target scene is already in memory; nothing is written.
        TransferRefusedError
            The layouts match below the threshold; nothing is written.
        """
        from knowledge.transfer.scene_transfer import transfer_knowledge

        def read() -> tuple[SceneKnowledge, Scene, int, str]:
            with Session(self._reader) as s:
                self._refuse_existing(s, target_scene.name)
                row = self._scene_row(s, source_scene_name)
                return self._load(s, row), stored_scene(s, row), int(row.revision), row.preset

        from knowledge.pipeline.presets import Preset

        source_k, source_scene, source_revision, source_preset = self._retrying(read)
        p = preset if isinstance(preset, Preset) else \
            get_preset(source_preset if preset is None else preset)
        result = transfer_knowledge(source_k, source_scene, target_scene, p, params,
                                    atlas=self.atlas)
        k = result.knowledge
        self._seed_objects(k, target_scene, p.name, transferred=set(result.objects))
        match = result.match.to_json_dict()

        def work() -> None:
            try:
                with Session(self.engine) as s, s.begin():
                    self._refuse_existing(s, target_scene.name)
                    write_transferred(
                        s, target_scene, p.name, k, source=source_scene_name,
                        source_revision=source_revision, match=match,
                        areas=len(result.areas), edges=int(result.edges_transferred),
                        left_behind=(_count(result.areas_left_behind),
                                     _count(result.edges_left_behind)))
            except IntegrityError:  # created by another process meanwhile
                with Session(self._reader) as s:
                    self._refuse_existing(s, target_scene.name)
                raise
            finally:
                self._cache.pop(target_scene.name, None)

        self._retrying(work)
        return result

    def _seed_objects(self, k: SceneKnowledge, scene: Scene, preset: str, *,
                      transferred: set[str]) -> None:
        """(Re-)register the scene file's objects a transfer seeded no evidence for, as a replay would.

        Each starts from the class knowledge of the memory's scenes where
        there is some, else from the Atlas (its container is replaced).
        """
        from knowledge.pipeline.learning import register_object

        missing = [n for n in scene.objects if n not in transferred
                   and (n not in k.containers or k.containers[n].n_actions == 0)]
        if not missing:
            return

        def read() -> dict[str, tuple[HandlingPrior | None, ClassEvidence | None]]:
            with Session(self._reader) as s:
                return {n: self._class_prior(s, scene.objects[n].class_name, scene.objects[n].grasp,
                                             preset=preset, exclude_scene=None) for n in missing}

        priors = self._retrying(read)
        for n in missing:
            spec = scene.objects[n]
            prior, evidence = priors[n]
            if n in k.containers and evidence is None:
                continue  # the transfer registered it with the Atlas prior already
            k.containers.pop(n, None)
            register_object(k, n, spec.class_name, spec.grasp, lambda c, g, p=prior: p)
            if evidence is not None and prior is not None:
                k.container(n).provenance = CLASS_PROVENANCE

    def most_similar_scene(self, target_scene: Scene, *, params: TransferParams | None = None) \
            -> tuple[str, SurfaceMatch] | None:
        """The scene in memory whose layout matches ``target_scene``'s best (by geometry alone).

        Parameters
        ----------
        target_scene : Scene
            A scene of that name in memory is not considered.
        params : TransferParams, optional

        Returns
        -------
        (name, SurfaceMatch) or None
            The best match, whatever its score (compare it with
            ``params.min_match_score``); ``None`` when the memory holds no
            other scene with surfaces. Ties: the first name.
        """
        from knowledge.transfer.surface_matching import match_surfaces

        def read() -> list[tuple[str, Scene, list[dict[str, Any]]]]:
            with Session(self._reader) as s:
                rows = s.execute(select(SceneRow).where(SceneRow.name != target_scene.name)
                                 .order_by(SceneRow.name)).scalars().all()
                return [(r.name, stored_scene(s, r), self._stored_parts(s, r)["areas"])
                        for r in rows]

        best: tuple[str, SurfaceMatch] | None = None
        for name, scene, areas in self._retrying(read):
            if not scene.surfaces:
                continue
            # as transfer_knowledge matches: the source's areas weighted by their point counts
            centres = np.array([a["center"] for a in areas], dtype=float).reshape(-1, 3)
            weights = np.array([a["count"] for a in areas], dtype=float)
            match = match_surfaces(scene.surfaces, target_scene.surfaces, params,
                                   source_areas=centres, area_weights=weights)
            if best is None or match.score > best[1].score:
                best = (name, match)
        return best

    # --------------------------------------------------------------- learning
    def learn(self, scene: str, actions: Sequence[ObservedAction]) -> list[LearnedAction]:
        """Learn actions, all in one transaction (all are written, or none).

        Parameters
        ----------
        scene : str
        actions : sequence of ObservedAction
            In time order. An action whose recording already holds it is
            skipped (``skipped=True``): replaying adds nothing.

        Returns
        -------
        list of LearnedAction, one per input action

        Raises
        ------
        UnknownNameError
            No such scene, or an unknown recording id.
        ConfigurationError, TrajectoryError
            A malformed action; nothing of the batch is written.
        StoreError
            An action index beyond the recording's progress (a gap), or
            beyond its number of actions.
        DatabaseUnavailableError
            The database connection was lost on every one of
            :attr:`connection_attempts` tries; nothing of the batch is written.
        DatabaseFullError
            The disk is full; nothing of the batch is written.
        """
        def work(s: Session, w: BatchWriter) -> list[LearnedAction]:
            return [self._learn_one(s, w, item) for item in actions]

        return self._transaction(scene, work)

    def _learn_one(self, s: Session, w: BatchWriter, item: ObservedAction) -> LearnedAction:
        rec = w.recording(s, item.recording_id)
        if rec is None:
            raise UnknownNameError(f"no recording with id {item.recording_id} in scene "
                                   f"{w.scene.name!r}")
        if item.index < rec.actions_done:
            return LearnedAction(item.record, skipped=True)
        if item.index != rec.actions_done:
            raise StoreError(f"recording {rec.source}: action {item.index} given, but only "
                             f"{rec.actions_done} of its actions are in memory (actions must come "
                             f"in order)")
        if rec.n_actions is not None and item.index >= rec.n_actions:
            raise StoreError(f"recording {rec.source}: action {item.index} given, but the "
                             f"recording holds {rec.n_actions} actions (0..{rec.n_actions - 1})")
        action = item.record
        if action.object not in w.k.containers:
            self._register(s, w, action.object, action.class_name, action.grasp)
        update = w.k.learn(action, history=lambda areas: w.history(s, areas))
        record = w.add_action(s, rec, item.index, update, item.trajectory)
        return LearnedAction(record)

    # ---------------------------------------------------------------- reading
    def functionality_map(self, scene: str, revision: int | None = None) -> nx.MultiDiGraph:
        """The scene's Functionality Map, now or as of a past revision.

        Parameters
        ----------
        scene : str
        revision : int, optional
            ``None``: the current knowledge (full Object Container records under
            ``objects``). A number: the map right after that revision, rebuilt
            from the revisions' change records (per-object summaries).

        Returns
        -------
        networkx.MultiDiGraph
            Besides the map's own graph attributes, ``preset`` (the scene's) and
            ``surfaces``: the scene file's support surfaces, each a dict with
            ``name``, ``center`` ``[x, y, z]``, ``normal`` ``[x, y, z]`` and
            ``size`` ``[width, depth]`` (in the scene file's order; ``None`` for an
            unbounded extent).

        Raises
        ------
        UnknownNameError
            No such scene.
        ConfigurationError
            A revision outside ``0 .. head``.
        """
        def read() -> nx.MultiDiGraph:
            with Session(self._reader) as s:
                row = self._scene_row(s, scene)
                head = int(row.revision)
                if revision is None:
                    G = self._read_map(s, row)
                else:
                    _check_revision(scene, revision, head)
                    G = self._map_at(scene, self._revision_rows(s, row.id, revision), int(revision))
                    G.graph["revision"] = int(revision)
                G.graph["preset"] = row.preset
                G.graph["surfaces"] = self._surfaces(s, int(row.id))
                return G

        return self._retrying(read)

    @staticmethod
    def _surfaces(s: Session, scene_id: int) -> list[dict[str, Any]]:
        """The scene's surface rows as plain dicts (``name``, ``center``, ``normal``, ``size``)."""
        rows = s.execute(select(Surface).where(Surface.scene_id == scene_id)
                         .order_by(Surface.id)).scalars()
        return [{"name": r.name, "center": _json_floats(r.center), "normal": _json_floats(r.normal),
                 "size": _json_floats(r.size)} for r in rows]

    def revisions(self, scene: str, *, since: int = 0) -> list[dict[str, Any]]:
        """The scene's revisions after ``since``, oldest first.

        Returns
        -------
        list of dict
            ``number``, ``kind``, ``reason``, ``action_id``, ``changes`` and
            ``cause`` (:func:`working_memory.history.cause_of`: the action's
            ``object`` and ``t_start`` [s], the ``hypothesis`` confirmed, the
            revision ``reverted_to``; ``None`` when nothing is known).

        Raises
        ------
        UnknownNameError
            No such scene.
        ConfigurationError
            A negative ``since``.
        """
        if int(since) < 0:
            raise ConfigurationError(f"since must be >= 0, got {since}")

        def read() -> list[dict[str, Any]]:
            with Session(self._reader) as s:
                row = self._scene_row(s, scene)
                q = _with_action(select(Revision, SceneObject.name, Action.t_start),
                                 Revision.action_id) \
                    .where(Revision.scene_id == row.id, Revision.number > int(since)) \
                    .order_by(Revision.number)
                return [{"number": r.number, "kind": r.kind, "reason": r.reason,
                         "action_id": r.action_id, "changes": r.changes,
                         "cause": cause_of(r.kind, r.changes or {},
                                           None if name is None else (name, t_start))}
                        for r, name, t_start in s.execute(q)]

        return self._retrying(read)

    def surprises(self, scene: str, object: str | None = None) -> list[dict[str, Any]]:
        """The surprise events the scene's actions raised, oldest first.

        Parameters
        ----------
        scene : str
        object : str, optional
            Only those of this object.

        Returns
        -------
        list of dict
            ``object``, ``t_start`` (of the action, s), ``kind``, ``score``
            (bits), ``expected``, ``observed``, ``hypothesis`` (id or
            ``None``) and ``revision`` (the action's). Also the surprises of
            actions a revert took out of the knowledge: they were observed.

        Raises
        ------
        UnknownNameError
            No such scene, or no such object in it.
        """
        def read() -> list[dict[str, Any]]:
            with Session(self._reader) as s:
                row = self._scene_row(s, scene)
                q = _with_action(select(SurpriseRow, SceneObject.name, Action.t_start),
                                 SurpriseRow.action_id) \
                    .where(SurpriseRow.scene_id == row.id) \
                    .order_by(SurpriseRow.revision, SurpriseRow.id)
                if object is not None:
                    self._object_row(s, row, object)
                    q = q.where(SceneObject.name == object)
                out = []
                for e, name, t_start in s.execute(q):
                    details = dict(e.details or {})
                    out.append({"object": e.object or name, "t_start": t_start, "kind": e.kind,
                                "score": e.score, "expected": details.get("expected"),
                                "observed": details.get("observed"), "hypothesis": e.hypothesis,
                                "revision": e.revision})
                return out

        return self._retrying(read)

    def hypotheses(self, scene: str) -> list[dict[str, Any]]:
        """The scene's hypotheses in their current status, in the order they were opened.

        Returns
        -------
        list of dict
            ``Hypothesis.to_json_dict()`` fields (``id``, ``object``, ``kind``,
            ``from``, ``to``, ``status``, ``revision`` of the last status
            change, ``property``, ``support``, ``against``) and
            ``opened_revision``.

        Raises
        ------
        UnknownNameError
            No such scene.
        """
        from knowledge.surprise.events import Hypothesis

        def read() -> list[dict[str, Any]]:
            with Session(self._reader) as s:
                row = self._scene_row(s, scene)
                rows = s.execute(select(HypothesisRow).where(HypothesisRow.scene_id == row.id)
                                 .order_by(HypothesisRow.opened_revision,
                                           HypothesisRow.id)).scalars()
                return [{**Hypothesis.from_dict(h.data).to_json_dict(), "status": h.status,
                         "revision": h.revision, "opened_revision": h.opened_revision}
                        for h in rows]

        return self._retrying(read)

    @staticmethod
    def _object_row(s: Session, row: SceneRow, name: str) -> SceneObject:
        """The object's row (also of an object a revert took out of the knowledge)."""
        obj = s.execute(select(SceneObject).where(SceneObject.scene_id == row.id,
                                                  SceneObject.name == name)).scalar_one_or_none()
        if obj is None:
            known = s.execute(select(SceneObject.name).where(SceneObject.scene_id == row.id)
                              .order_by(SceneObject.name)).scalars().all()
            raise UnknownNameError(f"scene {row.name!r} has no object {name!r}; known: "
                                   f"{', '.join(known) or 'none'}")
        return obj

    # ---------------------------------------------------------------- history
    @staticmethod
    def _revision_rows(s: Session, scene_id: int, upto: int | None = None) -> list[RevisionRow]:
        q = select(Revision.number, Revision.kind, Revision.action_id, Revision.changes) \
            .where(Revision.scene_id == scene_id).order_by(Revision.number)
        if upto is not None:
            q = q.where(Revision.number <= int(upto))
        return [RevisionRow(int(n), k, a, c or {}) for n, k, a, c in s.execute(q)]

    @staticmethod
    def _map_at(scene: str, revisions: Sequence[RevisionRow], number: int) -> nx.MultiDiGraph:
        return map_as_of(scene, ((r.number, r.changes) for r in revisions if r.number <= number))

    def diff(self, scene: str, a: int, b: int) -> dict[str, Any]:
        """What changed between the maps as of revisions ``a`` and ``b``.

        Parameters
        ----------
        scene : str
        a, b : int
            Revisions in ``0 .. head`` (``a`` after ``b`` gives the change backwards).

        Returns
        -------
        dict
            ``scene``, ``from`` (``a``), ``to`` (``b``) and the fields of
            :func:`working_memory.history.diff_maps`: ``actions``,
            ``unassigned_actions``, ``objects`` (state and summary fields that
            differ, before/after), ``areas`` (added, removed, moved: centre
            shift in m), ``edges`` (added, removed, changed counts).

        Raises
        ------
        UnknownNameError
            No such scene.
        ConfigurationError
            A revision outside ``0 .. head``.
        """
        def read() -> dict[str, Any]:
            with Session(self._reader) as s:
                row = self._scene_row(s, scene)
                head = int(row.revision)
                for name, n in (("A", a), ("B", b)):
                    _check_revision(scene, n, head, f"{name} = ")
                revs = self._revision_rows(s, row.id, max(int(a), int(b)))
                return {"scene": scene, "from": int(a), "to": int(b),
                        **diff_maps(self._map_at(scene, revs, int(a)),
                                    self._map_at(scene, revs, int(b)))}

        return self._retrying(read)

    def revert(self, scene: str, *, to: int) -> int:
        """Make the scene's knowledge what it was right after revision ``to``, as a new revision.

        One transaction on the locked scene. The knowledge of revision ``to``
        is rebuilt by re-learning, in process, the registrations and actions
        effective at ``to`` (:func:`working_memory.history.effective_steps`:
        a revert's are those of its target) from their stored rows; the
        scene's head rows are rewritten to it, and a ``reverted`` revision
        records the whole map (so the map as of the new head equals the map
        as of ``to``) and ``"reverted_to": to``. History stays append-only:
        the revisions and the action rows after ``to`` stay (the actions are
        no longer part of the knowledge), and a revert can itself be reverted.
        The recordings' progress stays too: replaying a recording again adds
        nothing, also when a revert took its actions out.

        Parameters
        ----------
        scene : str
        to : int
            A revision in ``1 .. head - 1`` that ends a learning step (not the
            action revision of a step that confirmed a hypothesis or fused
            areas afterwards, nor a structural change before its action).

        Returns
        -------
        int
            The new head revision (the ``reverted`` one). When the head already
            is a revert to ``to``, nothing is written and its number is
            returned: a retried revert whose commit went through is not
            repeated.

        Raises
        ------
        UnknownNameError
            No such scene.
        ConfigurationError
            ``to`` outside ``1 .. head - 1`` or in the middle of a learning step.
        StoreError
            Re-learning does not give the map of revision ``to`` (e.g. the
            Atlas or the learner changed since). Nothing is written on any error.
        """
        def work() -> int:
            try:
                with Session(self.engine) as s, s.begin():
                    return self._revert_once(s, scene, int(to))
            finally:
                self._cache.pop(scene, None)

        return self._retrying(work)

    def _revert_once(self, s: Session, scene: str, to: int) -> int:
        """One try of :meth:`revert`, in the session's transaction."""
        row = self._scene_row(s, scene, lock=True)
        revs = self._revision_rows(s, row.id)
        check_target(scene, revs, to)
        if revs[-1].kind == "reverted" and revs[-1].changes.get("reverted_to") == to:
            return revs[-1].number  # done already (by a try whose commit's answer was lost)
        stored = {int(r.id): r._asdict() for r in s.execute(
            select(Action.id, Action.revision, Action.acceleration_class, *RECORD_COLUMNS,
                   SceneObject.name, SceneObject.class_name)
            .join(SceneObject, Action.object_id == SceneObject.id)
            .where(Action.scene_id == row.id))}
        fallback = {name: (cls, grasp) for name, cls, grasp in s.execute(
            select(SceneObject.name, SceneObject.class_name, SceneObject.grasp)
            .where(SceneObject.scene_id == row.id))}
        confirmed_at = {(int(r.action_id), str(r.changes.get("hypothesis"))): r.number
                        for r in revs if r.kind == "hypothesis_confirmed" and r.action_id is not None}
        re = relearn(scene, get_preset(row.preset), effective_steps(revs, to),
                     {i: stored_record(d, d["name"], d["class_name"]) for i, d in stored.items()},
                     {i: int(d["revision"]) for i, d in stored.items()},
                     self.atlas.registration_prior, fallback, confirmed_at)
        k = re.knowledge
        head = SceneRows.load(s, row.id)
        head_objects = s.execute(select(SceneObject.name).where(
            SceneObject.scene_id == row.id, SceneObject.active.is_(True))).scalars().all()
        changes = revert_changes(k, to, head.areas, head.edges, head_objects)
        difference = diff_maps(self._map_at(scene, revs, to), map_as_of(scene, [(to, changes)]))
        if not is_empty(difference):
            raise StoreError(
                f"scene {scene!r}: cannot revert to revision {to}: re-learning its "
                f"{len(re.records)} actions does not give the map of revision {to} "
                f"({_first_difference(difference)}); was the Atlas or the learner changed since? "
                f"Nothing was changed")
        number = int(row.revision) + 1
        columns = ("start_area", "end_area", "acceleration_class")
        updates = [{"id": i, **{c: getattr(r, c) for c in columns
                                if getattr(r, c) != stored[i][c]}}
                   for i, r in re.records.items()
                   if any(getattr(r, c) != stored[i][c] for c in columns)]
        rewrite_scene(s, row, k, revision=number, active_actions=sorted(re.records),
                      action_updates=updates, hypotheses=re.hypotheses)
        s.add(Revision(scene_id=row.id, number=number, kind="reverted", changes=changes,
                       reason=f"reverted to revision {to} ({plural(k.n_actions, 'action')}, "
                              f"{plural(len(k.containers), 'object')} as then)"))
        s.flush()
        logger.info("scene %s: reverted to revision %d as revision %d", scene, to, number)
        return number

    def iter_actions(self, scene: str, *, trajectories: bool = False,
                     reverted: bool = False) -> Iterator[dict[str, Any]]:
        """The scene's stored actions in the order they were learned.

        Parameters
        ----------
        scene : str
        trajectories : bool
            Also decode each action's trajectory (key ``trajectory``, a
            :class:`Trajectory`; positions and quaternions at float32 precision,
            times exact), e.g. to re-learn with another preset.
        reverted : bool
            Also the actions a revert took out of the knowledge (default:
            only those the knowledge is learned from).

        Yields
        ------
        dict
            The contract's action fields plus ``revision``, ``n_samples``,
            ``recording`` (source), ``index`` (within the recording) and
            ``active`` (part of the knowledge).

        Notes
        -----
        Not retried on a lost connection (a generator cannot be restarted
        unseen): :class:`DatabaseUnavailableError` reaches the caller.
        """
        with Session(self._reader) as s:
            row = self._scene_row(s, scene)
            q = (select(Action, SceneObject.name, SceneObject.class_name, Recording.source)
                 .join(SceneObject, Action.object_id == SceneObject.id)
                 .join(Recording, Action.recording_id == Recording.id)
                 .where(Action.scene_id == row.id).order_by(Action.revision))
            if not reverted:
                q = q.where(Action.active.is_(True))
            for a, name, cls, source in s.execute(q):
                out = {"object": name, "class": cls, "t_start": a.t_start, "t_end": a.t_end,
                       "start_area": a.start_area, "end_area": a.end_area, "mode": a.mode,
                       "path": a.path, "rotation": a.rotation,
                       "max_acceleration": a.max_acceleration,
                       "acceleration_class": a.acceleration_class, "pickup_speed": a.pickup_speed,
                       "grasp": a.grasp, "start_position": a.start_position,
                       "end_position": a.end_position, "revision": a.revision,
                       "n_samples": a.n_samples, "recording": source, "index": a.index,
                       "active": bool(a.active)}
                if trajectories:
                    t, position, orientation = decode_trajectory(a.trajectory_t, a.trajectory_pose)
                    out["trajectory"] = Trajectory(t, position, orientation, name=name)
                yield out


#: :attr:`ObjectContainer.provenance` of a container seeded from class knowledge.
CLASS_PROVENANCE = "class"


def _count(value: Any) -> int:
    """A count a result gives as a number or as the list of what it counts."""
    if value is None:
        return 0
    return len(value) if isinstance(value, (list, tuple, set, dict)) else int(value)


def _pooled_text(ev: ClassEvidence) -> str:
    """``12 actions of 2 objects in scenes a, b``."""
    return (f"{plural(ev.n_actions, 'action')} of {plural(len(ev.objects), 'object')} in "
            f"{'scene' if len(ev.scenes) == 1 else 'scenes'} {', '.join(ev.scenes)}")


def _class_weighting(preset: str) -> dict[str, float]:
    """``discount`` and ``max_weight`` of class knowledge: the preset's transfer parameters.

    Pooled class evidence is discounted like transferred evidence
    (:attr:`TransferParams.evidence_discount`, capped at
    :attr:`TransferParams.max_pseudo_actions`).
    """
    params = transfer_params(preset)
    return {"discount": float(params.evidence_discount),
            "max_weight": float(params.max_pseudo_actions)}


def _check_revision(scene: str, revision: int, head: int, label: str = "") -> None:
    """Refuse a revision outside ``0 .. head`` (:class:`ConfigurationError` naming it)."""
    if not 0 <= int(revision) <= head:
        raise ConfigurationError(f"scene {scene!r}: revision {label}{revision} is outside 0..{head}")


def _with_action(q: Select, action_id: Any) -> Select:
    """``q`` joined (outer) to the action of ``action_id`` and to that action's object."""
    return q.outerjoin(Action, action_id == Action.id) \
        .outerjoin(SceneObject, Action.object_id == SceneObject.id)


def _first_difference(diff: dict[str, Any]) -> str:
    """The first difference a :func:`working_memory.history.diff_maps` result names, briefly."""
    for name in ("actions", "unassigned_actions"):
        if diff[name]["before"] != diff[name]["after"]:
            return f"{name} {diff[name]['after']} instead of {diff[name]['before']}"
    if diff["objects"]:
        o = diff["objects"][0]
        return f"object {o['object']!r} differs in {', '.join(o['fields']) or 'state'}"
    for part in ("areas", "edges"):
        for what, items in diff[part].items():
            if items:
                return f"{part} {what}: {len(items)}"
    return "no difference"
