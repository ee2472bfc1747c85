"""The run store: one SQLite file per run (RUN/run.sqlite, WAL mode) holding everything a run produces.

The file identifies itself with ``PRAGMA application_id`` (APPLICATION_ID) and
``PRAGMA user_version`` (SCHEMA_VERSION); anything else is refused with a RunStoreError, as
are corrupted files. Each result is written in one transaction, after its artefact folder is
complete, so a run killed at any moment leaves no half-written record. WAL mode lets readers
(``hexsitl runs show``) open the store while a run writes to it.
"""

from __future__ import annotations

import contextlib
import json
import sqlite3
import zlib
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from hexsitl import layout
from hexsitl.errors import HexsitlError, RunStoreError
from hexsitl.evolution.config import EvolutionConfig
from hexsitl.evolution.records import GenerationRecord, IndividualRecord, TrainingRecord

APPLICATION_ID = 0x48585254  # "HXRT"
SCHEMA_VERSION = 1
_MAGIC = b"SQLite format 3\x00"

_SCHEMA = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE sessions (id INTEGER PRIMARY KEY, started TEXT NOT NULL, ended TEXT, host TEXT,
    pid INTEGER, execution TEXT, outcome TEXT);
CREATE TABLE individuals (id INTEGER PRIMARY KEY, generation INTEGER NOT NULL, slot INTEGER NOT NULL,
    parent INTEGER REFERENCES individuals(id), genome TEXT NOT NULL, attempts INTEGER NOT NULL,
    mutation TEXT, repair TEXT NOT NULL, feasible INTEGER NOT NULL, hover TEXT NOT NULL,
    novelty REAL, created TEXT NOT NULL);
CREATE TABLE trainings (key TEXT PRIMARY KEY, kind TEXT NOT NULL,
    individual INTEGER REFERENCES individuals(id), replicate INTEGER, genome TEXT NOT NULL,
    seed INTEGER NOT NULL, trained INTEGER NOT NULL, fitness REAL NOT NULL, gates INTEGER,
    lap_time REAL, max_reward REAL, crashed INTEGER, steps INTEGER, out_dir TEXT, model_path TEXT,
    normalisation_path TEXT, dynamics TEXT, extra TEXT NOT NULL, train_seconds REAL,
    eval_seconds REAL, seconds REAL, host TEXT, pid INTEGER, finished TEXT NOT NULL);
CREATE TABLE curves (key TEXT PRIMARY KEY REFERENCES trainings(key), episodes INTEGER NOT NULL,
    rewards BLOB NOT NULL, steps BLOB NOT NULL);
CREATE TABLE generations (generation INTEGER PRIMARY KEY, population TEXT NOT NULL,
    fitness TEXT NOT NULL, best_fitness REAL NOT NULL, mean_fitness REAL NOT NULL,
    diversity REAL NOT NULL, novelty REAL, finished TEXT NOT NULL);
"""
_TABLES = {"meta", "sessions", "individuals", "trainings", "curves", "generations"}
#: the columns every INSERT names, in the order of its values
_COLUMNS = {
    "meta": ("key", "value"),
    "individuals": ("id", "generation", "slot", "parent", "genome", "attempts", "mutation", "repair",
                    "feasible", "hover", "novelty", "created"),
    "trainings": ("key", "kind", "individual", "replicate", "genome", "seed", "trained", "fitness", "gates",
                  "lap_time", "max_reward", "crashed", "steps", "out_dir", "model_path", "normalisation_path",
                  "dynamics", "extra", "train_seconds", "eval_seconds", "seconds", "host", "pid", "finished"),
    "curves": ("key", "episodes", "rewards", "steps"),
    "generations": ("generation", "population", "fitness", "best_fitness", "mean_fitness", "diversity",
                    "novelty", "finished"),
}


def _insert(table: str, verb: str = "INSERT") -> str:
    """An INSERT statement into `table` that names its columns (`_COLUMNS`), one ? per column."""
    columns = _COLUMNS[table]
    return f"{verb} INTO {table} ({', '.join(columns)}) VALUES ({', '.join('?' * len(columns))})"


def now() -> str:
    """UTC timestamp, ISO 8601, seconds."""
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def store_path(run) -> Path:
    """RUN/run.sqlite for a run folder (a path to the .sqlite file itself is accepted too)."""
    p = Path(run)
    return p if p.suffix == ".sqlite" else p / layout.RUN_STORE


def _blob(values, dtype: str) -> bytes:
    return zlib.compress(np.ascontiguousarray(values, dtype=dtype).tobytes(), 6)


def _unblob(data: bytes, dtype: str) -> np.ndarray:
    return np.frombuffer(zlib.decompress(data), dtype=dtype).copy()


def _json(value) -> str | None:
    return None if value is None else json.dumps(value, allow_nan=False)


def _load(text):
    return None if text is None else json.loads(text)


def _genome(text) -> np.ndarray:
    """A stored genome: a JSON (n, 6) array of finite numbers (ValueError otherwise)."""
    g = np.array(json.loads(text), dtype=float)
    if g.ndim != 2 or g.shape[1] != 6 or not np.isfinite(g).all():
        raise ValueError(f"a genome is an (n, 6) array of finite numbers, got shape {g.shape}")
    return g


def _training(r: dict) -> TrainingRecord:
    r = {**r, "genome": _genome(r["genome"]), "dynamics": _load(r["dynamics"]), "extra": _load(r["extra"])}
    for name in ("trained", "crashed"):
        r[name] = None if r[name] is None else bool(r[name])
    return TrainingRecord(**r)


class RunStore:
    """Access to one run's SQLite store. Open with `create` (new run) or `open` (existing)."""

    def __init__(self, path: Path, conn: sqlite3.Connection, readonly: bool):
        self.path = path
        self.run_dir = path.parent
        self.readonly = readonly
        self._conn = conn
        self._config: EvolutionConfig | None = None

    # ---- opening -------------------------------------------------------------------------
    @classmethod
    def create(cls, run, config: EvolutionConfig) -> RunStore:
        """Create RUN/run.sqlite for a new run; RunStoreError if the folder already holds one."""
        path = store_path(run)
        if path.exists():
            raise RunStoreError(f"{path.parent} already holds a run; resume it with --resume {path.parent}")
        path.parent.mkdir(parents=True, exist_ok=True)
        conn = sqlite3.connect(path, timeout=30.0, isolation_level=None)
        try:
            conn.execute("PRAGMA journal_mode=WAL")
            conn.execute(f"PRAGMA application_id={APPLICATION_ID}")
            conn.execute(f"PRAGMA user_version={SCHEMA_VERSION}")
            conn.execute("BEGIN")
            for statement in _SCHEMA.split(";"):
                if statement.strip():
                    conn.execute(statement)
            from hexsitl import __version__
            from hexsitl.optimal.stack import solver_stack

            meta = {"format": "hexsitl-run", "schema_version": SCHEMA_VERSION,
                    "hexsitl_version": __version__, "stack": solver_stack(), "config": config.to_dict(),
                    "created": now(), "status": "created"}
            conn.executemany(_insert("meta"), [(k, _json(v)) for k, v in meta.items()])
            conn.execute("COMMIT")
        except BaseException:
            conn.close()
            path.unlink(missing_ok=True)
            raise
        store = cls(path, cls._configure(conn), readonly=False)
        store._config = config
        return store

    @staticmethod
    def _configure(conn: sqlite3.Connection) -> sqlite3.Connection:
        conn.execute("PRAGMA synchronous=NORMAL")  # WAL + NORMAL: durable across process kills
        conn.execute("PRAGMA foreign_keys=ON")
        conn.execute("PRAGMA busy_timeout=30000")
        return conn

    @classmethod
    def open(cls, run, readonly: bool = True, check: bool = False) -> RunStore:
        """Open an existing store; `check` also runs SQLite's integrity quick_check.

        Raises:
            RunStoreError: no store, not SQLite, a foreign SQLite file (application_id), another
                schema version, or a corrupted file.
        """
        path = store_path(run)
        if not path.is_file():
            raise RunStoreError(f"no run store at {path}")
        try:
            with path.open("rb") as fh:
                head = fh.read(100)
        except OSError as exc:
            raise RunStoreError(f"{path}: cannot read ({exc.strerror})") from None
        if not head.startswith(_MAGIC):
            raise RunStoreError(f"{path}: not a hexsitl run store (not an SQLite database)")
        try:
            if readonly:
                conn = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True,
                                       timeout=30.0, isolation_level=None)
            else:
                conn = sqlite3.connect(path, timeout=30.0, isolation_level=None)
        except sqlite3.Error as exc:
            raise RunStoreError(f"{path}: cannot open ({exc})") from None
        try:
            cls._validate(path, conn, check)
            store = cls(path, cls._configure(conn), readonly)
            store._config = store._read_config()
        except sqlite3.DatabaseError as exc:
            conn.close()
            raise RunStoreError(f"{path}: corrupted run store ({exc})") from None
        except HexsitlError:
            conn.close()
            raise
        return store

    @staticmethod
    def _validate(path: Path, conn: sqlite3.Connection, check: bool) -> None:
        app = conn.execute("PRAGMA application_id").fetchone()[0]
        if app != APPLICATION_ID:
            raise RunStoreError(f"{path}: a foreign SQLite database (application_id {app:#x}), "
                                "not a hexsitl run store")
        version = conn.execute("PRAGMA user_version").fetchone()[0]
        if version != SCHEMA_VERSION:
            raise RunStoreError(f"{path}: run store schema version {version}; this hexsitl reads "
                                f"version {SCHEMA_VERSION}")
        tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if not _TABLES <= tables:
            raise RunStoreError(f"{path}: damaged run store, missing tables {sorted(_TABLES - tables)}")
        if check:
            verdict = conn.execute("PRAGMA quick_check").fetchone()[0]
            if verdict != "ok":
                raise RunStoreError(f"{path}: corrupted run store ({verdict})")

    def _read_config(self) -> EvolutionConfig:
        row = self._conn.execute("SELECT value FROM meta WHERE key='config'").fetchone()
        if row is None:
            raise RunStoreError(f"{self.path}: damaged run store, no config")
        try:
            return EvolutionConfig.from_dict(json.loads(row[0]))
        except (ValueError, HexsitlError) as exc:
            raise RunStoreError(f"{self.path}: damaged config ({exc})") from None

    def close(self) -> None:
        self._conn.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ---- low level -----------------------------------------------------------------------
    def _rows(self, sql: str, args=()) -> list[dict[str, Any]]:
        try:
            cur = self._conn.execute(sql, args)
            names = [d[0] for d in cur.description]
            return [dict(zip(names, r)) for r in cur.fetchall()]
        except sqlite3.DatabaseError as exc:
            raise RunStoreError(f"{self.path}: corrupted run store ({exc})") from None

    @contextlib.contextmanager
    def _transaction(self):
        if self.readonly:
            raise RunStoreError(f"{self.path}: opened read-only")
        try:
            self._conn.execute("BEGIN IMMEDIATE")
            try:
                yield self._conn
            except BaseException:
                self._conn.execute("ROLLBACK")
                raise
            self._conn.execute("COMMIT")
        except sqlite3.DatabaseError as exc:
            raise RunStoreError(f"{self.path}: cannot write ({exc})") from None

    # ---- meta and sessions ---------------------------------------------------------------
    @property
    def config(self) -> EvolutionConfig:
        if self._config is None:  # read by create and open; a bare RunStore(...) has none
            raise RunStoreError(f"{self.path}: the store was not opened with RunStore.create or RunStore.open")
        return self._config

    def meta(self, key: str, default=None):
        rows = self._rows("SELECT value FROM meta WHERE key=?", (key,))
        return self._decode(f"meta {key}", lambda: json.loads(rows[0]["value"])) if rows else default

    def _decode(self, what: str, read):
        """`read()` of a stored record, or RunStoreError naming the record that does not parse."""
        try:
            return read()
        except (ValueError, TypeError, KeyError, AttributeError) as exc:
            raise RunStoreError(f"{self.path}: damaged run store, {what} does not parse ({exc})") from None

    def set_meta(self, key: str, value) -> None:
        with self._transaction() as c:
            c.execute(_insert("meta", "INSERT OR REPLACE"), (key, _json(value)))

    def begin_session(self, execution: dict, host: str, pid: int) -> int:
        with self._transaction() as c:
            cur = c.execute("INSERT INTO sessions (started, host, pid, execution) VALUES (?, ?, ?, ?)",
                            (now(), host, pid, _json(execution)))
            return int(cur.lastrowid)

    def end_session(self, session: int, outcome: str) -> None:
        with self._transaction() as c:
            c.execute("UPDATE sessions SET ended=?, outcome=? WHERE id=?", (now(), outcome, session))

    def sessions(self) -> list[dict]:
        return self._rows("SELECT * FROM sessions ORDER BY id")

    # ---- individuals ---------------------------------------------------------------------
    def add_bodies(self, generation: int, bodies) -> None:
        """Insert the new bodies of a generation in one transaction.

        Args:
            bodies: sequence of (id, slot, Body, novelty).
        """
        rows = [(i, generation, slot, b.parent, _json(np.asarray(b.genome).tolist()), b.attempts,
                 _json(b.mutation), _json(list(b.repair_moves)), int(b.feasible), _json(b.hover),
                 novelty, now()) for i, slot, b, novelty in bodies]
        with self._transaction() as c:
            c.executemany(_insert("individuals"), rows)

    def individuals(self, generation: int | None = None) -> list[IndividualRecord]:
        sql, args = "SELECT * FROM individuals", tuple[object, ...]()
        if generation is not None:
            sql, args = sql + " WHERE generation=?", (generation,)
        return [self._decode(f"individual {r['id']}", lambda r=r: IndividualRecord(
            id=r["id"], generation=r["generation"], slot=r["slot"], parent=r["parent"],
            genome=_genome(r["genome"]), attempts=r["attempts"],
            mutation=_load(r["mutation"]), repair=_load(r["repair"]), feasible=bool(r["feasible"]),
            hover=_load(r["hover"]), novelty=r["novelty"])) for r in self._rows(sql + " ORDER BY id", args)]

    # ---- trainings -----------------------------------------------------------------------
    def add_training(self, task, finished=None, out_dir: str | None = None, reason: str | None = None) -> None:
        """Record one training in one transaction (finished=None: fitness 0 without training).

        Args:
            task: the IndividualTask.
            finished: the worker's Finished (paths relative to the out_dir), or None.
            out_dir: the artefact folder relative to the run folder.
            reason: why a body is not trained (finished=None), kept as extra.reason.
        """
        replicate = None if task.kind == "individual" else int(task.key.rsplit("/", 1)[1])
        common = (task.key, task.kind, task.individual, replicate, _json([list(a) for a in task.genome]),
                  task.seed)
        if finished is None:
            untrained = _json({"reason": reason} if reason else {})
            row: tuple = common + (0, 0.0) + (None,) * 9 + (untrained,) + (None,) * 5 + (now(),)
            with self._transaction() as c:
                c.execute(_insert("trainings"), row)
            return
        o = finished.outcome
        join = lambda p: None if p is None else f"{out_dir}/{p}"  # noqa: E731
        max_reward = None if o.max_reward is None else float(o.max_reward)
        row = common + (1, float(o.fitness), int(o.gates), o.lap_time, max_reward,
                        int(bool(o.crashed)), int(o.steps), out_dir, join(o.model_path),
                        join(o.normalisation_path), _json(finished.dynamics), _json(o.extra),
                        float(o.train_seconds), float(o.eval_seconds), float(finished.seconds),
                        finished.host, finished.pid, now())
        with self._transaction() as c:
            c.execute(_insert("trainings"), row)
            c.execute(_insert("curves"),
                      (task.key, int(o.episode_rewards.size), _blob(o.episode_rewards, "<f8"),
                       _blob(o.episode_steps, "<i8")))

    def trainings(self, kind: str | None = None) -> list[TrainingRecord]:
        sql, args = "SELECT * FROM trainings", tuple[object, ...]()
        if kind is not None:
            sql, args = sql + " WHERE kind=?", (kind,)
        out = []
        for r in self._rows(sql + " ORDER BY key", args):
            out.append(self._decode(f"training {r['key']}", lambda r=r: _training(r)))
        return out

    def training_keys(self) -> set[str]:
        return {r["key"] for r in self._rows("SELECT key FROM trainings")}

    def curve(self, key: str) -> tuple[np.ndarray, np.ndarray]:
        """(episode_rewards (T,), episode_steps (T,)) of a training; empty arrays if none."""
        rows = self._rows("SELECT rewards, steps FROM curves WHERE key=?", (key,))
        if not rows:
            return np.zeros(0), np.zeros(0, dtype=np.int64)
        try:
            return _unblob(rows[0]["rewards"], "<f8"), _unblob(rows[0]["steps"], "<i8")
        except zlib.error as exc:
            raise RunStoreError(f"{self.path}: corrupted learning curve of {key} ({exc})") from None

    # ---- generations ---------------------------------------------------------------------
    def add_generation(self, rec: GenerationRecord) -> None:
        with self._transaction() as c:
            c.execute(_insert("generations"),
                      (rec.generation, _json(list(rec.population)), _json(list(rec.fitness)),
                       rec.best_fitness, rec.mean_fitness, rec.diversity, rec.novelty, rec.finished))

    def generations(self) -> list[GenerationRecord]:
        out = []
        for r in self._rows("SELECT * FROM generations ORDER BY generation"):
            out.append(self._decode(f"generation {r['generation']}", lambda r=r: GenerationRecord(
                **{**r, "population": tuple(json.loads(r["population"])),
                   "fitness": tuple(json.loads(r["fitness"]))})))
        return out


__all__ = ["APPLICATION_ID", "RunStore", "SCHEMA_VERSION", "store_path"]
