"""``review.sqlite``: the sample index and the append-only decision log (SQLite, WAL).

Tables::

    meta(key, value)             dataset folder digest, format version
    samples(position, id, split, label, source, fingerprint, <rule values>)   the index, rebuilt when the
                                 dataset's split files change
    events(event_id, sample_id, fingerprint, reviewer, time_utc, decision, label, reason, note, caption,
           undoes, previous_json, origin)

``events`` is append-only (triggers refuse UPDATE and DELETE): an undo is a new event that names the
event it undoes, and ``previous_json`` keeps the reviewer's state of the sample before the event. Each
decision is committed with ``synchronous=FULL`` before it is acknowledged, so it survives ``kill -9``
(and a power cut) of the server.
"""

from __future__ import annotations

import dataclasses
import datetime
import fcntl
import json
import os
import sqlite3
import threading
from pathlib import Path

from drivemrp.errors import DriveMRPError
from drivemrp.review.sample_index import RULE_VALUE_FIELDS

REVIEW_DB_FILE = "review.sqlite"
SCHEMA_VERSION = 1
DECISIONS = ("accept", "reject", "relabel", "skip", "undo")
VERDICTS = ("accept", "reject", "relabel")     # the decisions that give a sample a reviewed state

_VALUE_COLUMNS = ", ".join(f"{name} REAL" for name in RULE_VALUE_FIELDS)
SCHEMA = f"""
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS samples (
    position INTEGER PRIMARY KEY, id TEXT UNIQUE NOT NULL, split TEXT NOT NULL, label TEXT NOT NULL,
    source TEXT NOT NULL, fingerprint TEXT NOT NULL, {_VALUE_COLUMNS});
CREATE TABLE IF NOT EXISTS events (
    event_id INTEGER PRIMARY KEY AUTOINCREMENT,
    sample_id TEXT NOT NULL, fingerprint TEXT NOT NULL, reviewer TEXT NOT NULL, time_utc TEXT NOT NULL,
    decision TEXT NOT NULL CHECK (decision IN ({", ".join(repr(d) for d in DECISIONS)})),
    label TEXT, reason TEXT, note TEXT, caption TEXT,
    undoes INTEGER REFERENCES events(event_id), previous_json TEXT, origin TEXT NOT NULL DEFAULT 'web');
CREATE INDEX IF NOT EXISTS events_by_sample ON events (sample_id);
CREATE TRIGGER IF NOT EXISTS events_no_update BEFORE UPDATE ON events
    BEGIN SELECT RAISE(ABORT, 'review events are append-only'); END;
CREATE TRIGGER IF NOT EXISTS events_no_delete BEFORE DELETE ON events
    BEGIN SELECT RAISE(ABORT, 'review events are append-only'); END;
"""


@dataclasses.dataclass(frozen=True)
class Event:
    event_id: int
    sample_id: str
    fingerprint: str
    reviewer: str
    time_utc: str
    decision: str
    label: str | None = None
    reason: str | None = None
    note: str | None = None
    caption: str | None = None
    undoes: int | None = None
    previous: dict | None = None
    origin: str = "web"

    def as_json(self) -> dict:
        return dataclasses.asdict(self)


_EVENT_COLUMNS = ("event_id", "sample_id", "fingerprint", "reviewer", "time_utc", "decision", "label", "reason",
                  "note", "caption", "undoes", "previous_json", "origin")


def _event_from_row(row) -> Event:
    values = dict(zip(_EVENT_COLUMNS, row))
    previous = values.pop("previous_json")
    return Event(**values, previous=json.loads(previous) if previous else None)


def utc_now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="milliseconds")


def _hold_writer_lock(db_path: Path):
    """An open ``<db>.lock`` holding an exclusive flock (released when closed, or when the process dies), or
    DriveMRPError naming the process that holds it."""
    lock_path = db_path.with_name(db_path.name + ".lock")
    handle = open(lock_path, "a+", encoding="utf-8")   # noqa: SIM115 (held open for the store's life)
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.seek(0)
        holder = handle.read().strip() or "another process"
        handle.close()
        raise DriveMRPError(f"{db_path}: in use by another review server or import ({holder}); stop it first, "
                            f"or review another dataset") from None
    handle.seek(0)
    handle.truncate()
    handle.write(f"pid {os.getpid()}")
    handle.flush()
    return handle


class ReviewStore:
    """One connection, used under one lock (the web server's worker threads share it). ``exclusive``: hold
    the store's writer lock, so that two servers (or a server and an import) never run on one log."""

    def __init__(self, path: str | Path, *, exclusive: bool = False):
        self.path = Path(path)
        self._writer_lock = _hold_writer_lock(self.path) if exclusive else None
        try:
            self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None, timeout=30.0)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=FULL")
            self._db.execute("PRAGMA foreign_keys=ON")
            self._db.executescript(SCHEMA)
        except sqlite3.DatabaseError as exc:
            if self._writer_lock is not None:
                self._writer_lock.close()
            raise DriveMRPError(f"{self.path}: not a review database ({exc}); move it away to start afresh") \
                from None
        self.lock = threading.RLock()
        version = self.meta("schema_version")
        if version is None:
            self.set_meta("schema_version", str(SCHEMA_VERSION))
        elif version != str(SCHEMA_VERSION):
            raise DriveMRPError(f"{self.path}: review schema version {version}, this DriveMRP reads "
                                f"{SCHEMA_VERSION}")

    def close(self) -> None:
        with self.lock:
            self._db.close()
            if self._writer_lock is not None:
                self._writer_lock.close()
                self._writer_lock = None

    # meta
    def meta(self, key: str) -> str | None:
        with self.lock:
            row = self._db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return row[0] if row else None

    def set_meta(self, key: str, value: str) -> None:
        with self.lock:
            self._db.execute("INSERT INTO meta (key, value) VALUES (?, ?) ON CONFLICT(key) DO UPDATE SET "
                             "value = excluded.value", (key, value))

    # the sample index
    def replace_samples(self, rows: list[dict], digest: str) -> None:
        columns = ["position", "id", "split", "label", "source", "fingerprint", *RULE_VALUE_FIELDS]
        with self.lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                self._db.execute("DELETE FROM samples")
                self._db.executemany(
                    f"INSERT INTO samples ({', '.join(columns)}) VALUES ({', '.join('?' * len(columns))})",
                    [(position, *(_sql_value(row[name]) for name in columns[1:])) for position, row in
                     enumerate(rows)])
                self._db.execute("INSERT INTO meta (key, value) VALUES ('dataset_digest', ?) ON CONFLICT(key) "
                                 "DO UPDATE SET value = excluded.value", (digest,))
                self._db.execute("COMMIT")
            except BaseException:
                self._db.execute("ROLLBACK")
                raise

    def sample_rows(self) -> list[dict]:
        columns = ["id", "split", "label", "source", "fingerprint", *RULE_VALUE_FIELDS]
        with self.lock:
            rows = self._db.execute(f"SELECT {', '.join(columns)} FROM samples ORDER BY position").fetchall()
        return [{name: (float("nan") if value is None and name in RULE_VALUE_FIELDS else value)
                 for name, value in zip(columns, row)} for row in rows]

    # the decision log
    def append(self, *, sample_id: str, fingerprint: str, reviewer: str, decision: str, label: str | None = None,
               reason: str | None = None, note: str | None = None, caption: str | None = None,
               undoes: int | None = None, previous: dict | None = None, origin: str = "web",
               time_utc: str | None = None) -> Event:
        if decision not in DECISIONS:
            raise ValueError(f"decision {decision!r}: expected one of {', '.join(DECISIONS)}")
        time_utc = time_utc or utc_now()
        previous_json = json.dumps(previous, sort_keys=True) if previous is not None else None
        with self.lock:
            cursor = self._db.execute(
                "INSERT INTO events (sample_id, fingerprint, reviewer, time_utc, decision, label, reason, note, "
                "caption, undoes, previous_json, origin) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (sample_id, fingerprint, reviewer, time_utc, decision, label, reason, note, caption, undoes,
                 previous_json, origin))
            event_id = int(cursor.lastrowid)
        return Event(event_id, sample_id, fingerprint, reviewer, time_utc, decision, label, reason, note, caption,
                     undoes, previous, origin)

    def events(self, sample_id: str | None = None) -> list[Event]:
        query = f"SELECT {', '.join(_EVENT_COLUMNS)} FROM events"
        with self.lock:
            rows = (self._db.execute(query + " WHERE sample_id = ? ORDER BY event_id", (sample_id,))
                    if sample_id is not None else self._db.execute(query + " ORDER BY event_id")).fetchall()
        return [_event_from_row(row) for row in rows]


def _sql_value(value):
    if isinstance(value, float) and value != value:  # NaN -> NULL
        return None
    return value


def default_db_path(data_dir: Path) -> Path:
    return Path(data_dir) / REVIEW_DB_FILE
