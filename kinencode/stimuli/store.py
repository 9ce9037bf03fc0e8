"""The answers database of ``kinencode collect``: SQLite (the standard ``sqlite3``), WAL, one transaction per answer.

One row per (observer, stimulus): ``observer, stimulus, order_index, order_seed, encodes, rt_ms, confidence,
received_at`` (UTC, ISO 8601). A resent answer equal to the stored one is a duplicate and stores nothing; a
different answer to the same stimulus by the same observer is a conflict and stores nothing either. Commits are
synchronous (``PRAGMA synchronous = FULL``): an answer acknowledged is on disk. The table ``meta`` names the stimulus
set (``set_sha256``, the SHA-256 of its manifest.json), so a database is never read against another set.
"""

from __future__ import annotations

import dataclasses
import datetime
import enum
import hashlib
import sqlite3
import threading
from pathlib import Path

from kinencode.errors import InputError
from kinencode.stimuli.readout import Response

__all__ = ["Answer", "AnswerStore", "Stored", "set_sha256"]

_SCHEMA = """
CREATE TABLE IF NOT EXISTS answers (
  observer TEXT NOT NULL, stimulus TEXT NOT NULL, order_index INTEGER NOT NULL, order_seed INTEGER NOT NULL,
  encodes INTEGER NOT NULL CHECK (encodes IN (0, 1)), rt_ms REAL, confidence INTEGER, received_at TEXT NOT NULL,
  PRIMARY KEY (observer, stimulus));
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
"""


def set_sha256(folder: str | Path) -> str:
    """The stimulus set's identity: SHA-256 of its manifest.json."""
    return hashlib.sha256((Path(folder) / "manifest.json").read_bytes()).hexdigest()


@dataclasses.dataclass(frozen=True)
class Answer:
    """One answer as stored: who, which stimulus, its place in the observer's order, "encodes" (1) or not, RT [ms],
    confidence (1 = guessing)."""

    observer: str
    stimulus: str
    order_index: int
    order_seed: int
    encodes: int
    rt_ms: float | None
    confidence: int | None


class Stored(enum.Enum):
    """What storing an answer did."""

    NEW = "stored"
    DUPLICATE = "duplicate"
    CONFLICT = "conflict"


class AnswerStore:
    """The database of one stimulus set; safe to share between threads (one connection behind a lock)."""

    def __init__(self, path: str | Path, set_id: str, *, create: bool = True) -> None:
        """Open (or with ``create``, create) the database at ``path`` for the set whose identity is ``set_id``.

        Raises:
            InputError: the file is not such a database, holds another set's answers, or is missing (create=False).
        """
        self.path = Path(path)
        if not create and not self.path.is_file():
            raise InputError(f"{self.path}: no such answers database")
        self._lock = threading.Lock()
        try:
            self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None)
            self._db.execute("PRAGMA journal_mode = WAL")
            self._db.execute("PRAGMA synchronous = FULL")
            self._db.executescript(_SCHEMA)
            row = self._db.execute("SELECT value FROM meta WHERE key = 'set_sha256'").fetchone()
        except sqlite3.DatabaseError as e:
            raise InputError(f"{self.path}: not an answers database of kinencode collect ({e})") from None
        if row is None:
            self._db.execute("INSERT INTO meta VALUES ('set_sha256', ?)", (set_id,))
        elif row[0] != set_id:
            raise InputError(f"{self.path}: holds the answers to another stimulus set (manifest SHA-256 "
                             f"{row[0][:12]}…, "
                             f"this set's {set_id[:12]}…)")

    def close(self) -> None:
        with self._lock:
            self._db.close()

    def add(self, a: Answer) -> Stored:
        """Store one answer in its own transaction (a duplicate or a conflict stores nothing)."""
        now = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="milliseconds")
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                cur = self._db.execute("INSERT INTO answers VALUES (?, ?, ?, ?, ?, ?, ?, ?) ON CONFLICT DO NOTHING",
                                       (a.observer, a.stimulus, a.order_index, a.order_seed, a.encodes, a.rt_ms,
                                        a.confidence, now))
                if cur.rowcount == 1:
                    self._db.execute("COMMIT")
                    return Stored.NEW
                old = self._db.execute("SELECT observer, stimulus, order_index, order_seed, encodes, rt_ms, confidence "
                                       "FROM answers WHERE observer = ? AND stimulus = ?",
                                       (a.observer, a.stimulus)).fetchone()
                self._db.execute("COMMIT")
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
        return Stored.DUPLICATE if Answer(*old) == a else Stored.CONFLICT

    def answered(self, observer: str) -> list[int]:
        """The order indices the observer has answered, ascending."""
        with self._lock:
            rows = self._db.execute("SELECT order_index FROM answers WHERE observer = ? ORDER BY order_index",
                                    (observer,)).fetchall()
        return [r[0] for r in rows]

    def progress(self) -> list[dict]:
        """Per observer: ``{observer, answered, last_answer_at}``, by observer id."""
        with self._lock:
            rows = self._db.execute("SELECT observer, COUNT(*), MAX(received_at) FROM answers GROUP BY observer "
                                    "ORDER BY observer").fetchall()
        return [{"observer": o, "answered": n, "last_answer_at": t} for o, n, t in rows]

    def count(self) -> int:
        with self._lock:
            return int(self._db.execute("SELECT COUNT(*) FROM answers").fetchone()[0])

    def responses(self) -> list[Response]:
        """Every answer as readout's :class:`~kinencode.stimuli.readout.Response`, by observer and stimulus."""
        with self._lock:
            rows = self._db.execute("SELECT observer, stimulus, encodes, rt_ms, confidence FROM answers "
                                    "ORDER BY observer, stimulus").fetchall()
        nan = float("nan")
        return [Response(o, s, int(e), nan if rt is None else float(rt), nan if c is None else float(c))
                for o, s, e, rt, c in rows]
