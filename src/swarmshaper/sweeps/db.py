"""The results database of a sweep: one SQLite file, one row per finished trial.

Schema version 1 (docs/sweeps.md)::

    meta(key TEXT PRIMARY KEY, value TEXT)            -- schema_version, created_by
    trials(key TEXT PRIMARY KEY, seed INTEGER, params TEXT, status TEXT,
           summary TEXT, wall_s REAL, host TEXT, study TEXT)

``params`` and ``summary`` are JSON text; ``status`` is ``'done'`` or
``'failed'`` (``summary`` is then ``{"error": "<one line>"}``).  The file is in
WAL mode, and every row is written in its own transaction as its trial ends,
so a sweep killed at any moment leaves only whole rows, and tools outside the
project can read the file while a sweep writes it.
"""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path
from typing import Any

from swarmshaper.errors import InputError

__all__ = ["SCHEMA_VERSION", "ResultsDB"]

SCHEMA_VERSION = 1

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS trials (
    key TEXT PRIMARY KEY,
    seed INTEGER NOT NULL,
    params TEXT NOT NULL,
    status TEXT NOT NULL CHECK (status IN ('done', 'failed')),
    summary TEXT NOT NULL,
    wall_s REAL NOT NULL,
    host TEXT NOT NULL,
    study TEXT NOT NULL
);
"""


class ResultsDB:
    """A sweep's SQLite results file (created if missing).

    Parameters
    ----------
    path
        The file.
    create
        False: a missing file is refused (``report`` reads, never creates).

    Raises
    ------
    InputError
        For a file that is not a swarmshaper results database, or one of
        another schema version (field ``--db``).
    """

    def __init__(self, path: str | Path, *, create: bool = True) -> None:
        self.path = Path(path)
        if not create and not self.path.is_file():
            raise InputError("--db", "no such results database", str(self.path))
        if self.path.exists() and not self.path.is_file():
            raise InputError("--db", "is not a file", str(self.path))
        if not self.path.parent.is_dir():
            raise InputError("--db", "its folder does not exist", str(self.path))
        try:
            self.con = sqlite3.connect(self.path, isolation_level=None)
            self.con.execute("PRAGMA journal_mode=WAL")
            self.con.execute("PRAGMA synchronous=NORMAL")
            tables = {r[0] for r in self.con.execute("SELECT name FROM sqlite_master")}
            if tables and not {"meta", "trials"} <= tables:
                raise InputError("--db", "is a SQLite file but not a sweep's results", str(path))
            self.con.executescript(_SCHEMA)
            self.con.execute(
                "INSERT OR IGNORE INTO meta VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),)
            )
            self.con.execute("INSERT OR IGNORE INTO meta VALUES ('created_by', 'swarmshaper')")
            (version,) = self.con.execute(
                "SELECT value FROM meta WHERE key = 'schema_version'"
            ).fetchone()
        except sqlite3.DatabaseError as e:
            raise InputError("--db", f"not a usable SQLite file ({e})", str(self.path)) from None
        if version != str(SCHEMA_VERSION):
            raise InputError(
                "--db",
                f"schema version {version}; this swarmshaper writes {SCHEMA_VERSION}",
                str(self.path),
            )

    def done_keys(self) -> set[str]:
        """Keys of every finished trial (done or failed)."""
        return {r[0] for r in self.con.execute("SELECT key FROM trials")}

    def summaries(self, keys: list[str]) -> dict[str, Any]:
        """``{key: summary}`` of the given keys that the database holds as done."""
        out: dict[str, Any] = {}
        for a in range(0, len(keys), 500):
            part = keys[a : a + 500]
            marks = ",".join("?" * len(part))
            for key, summary in self.con.execute(
                f"SELECT key, summary FROM trials WHERE status = 'done' AND key IN ({marks})",
                part,
            ):
                out[key] = json.loads(summary)
        return out

    def write(self, row: dict[str, Any]) -> None:
        """One finished trial, in its own transaction."""
        with self.con:
            self.con.execute("BEGIN")
            self.con.execute(
                "INSERT INTO trials VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    row["key"],
                    int(row["seed"]),
                    json.dumps(row["params"], sort_keys=True),
                    row["status"],
                    json.dumps(row["summary"]),
                    float(row["wall_s"]),
                    row["host"],
                    row["study"],
                ),
            )

    def rows(self) -> list[dict[str, Any]]:
        """Every trial row, params and summary parsed, in key order."""
        out = []
        for key, seed, params, status, summary, wall, host, study in self.con.execute(
            "SELECT key, seed, params, status, summary, wall_s, host, study FROM trials "
            "ORDER BY key"
        ):
            out.append(
                {
                    "key": key,
                    "seed": seed,
                    "params": json.loads(params),
                    "status": status,
                    "summary": json.loads(summary),
                    "wall_s": wall,
                    "host": host,
                    "study": study,
                }
            )
        return out

    def close(self) -> None:
        self.con.close()
