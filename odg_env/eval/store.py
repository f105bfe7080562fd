"""The league's results store: an append-only SQLite database of played matches.

One row of ``matches`` per match played: who (the entry names, the number of runs of each side and
each side's hash, :func:`odg_env.eval.league.entry_hash`), where (scenario, env id and version, config hash, league name and definition hash),
with what (package version, git commit, hardware, timestamp) and the per-episode records as numpy
arrays (``.npy`` bytes, read back with ``allow_pickle=False``). A match is identified by its *key*:
league hash, scenario, config hash and the two side hashes, so a new submission plays only the pairs
it adds, and a changed policy (a new hash) is played again. Rows are never updated or deleted; when a
key appears twice (two stores merged by hand), the newest row counts.

Every match is written in its own transaction (``with connection:``), so a killed run loses at most the
matches in flight. The default path is ``league.sqlite`` in the working directory (``--store``).
"""

from __future__ import annotations

import io
import json
import os
import platform
import sqlite3
import subprocess
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from odg_env.eval.benchmark import MatchResult

DEFAULT_STORE = "league.sqlite"

SCHEMA = """
CREATE TABLE IF NOT EXISTS matches (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    league TEXT NOT NULL,
    league_hash TEXT NOT NULL,
    scenario TEXT NOT NULL,
    env_id TEXT NOT NULL,
    env_version INTEGER NOT NULL,
    config_hash TEXT NOT NULL,
    defender TEXT NOT NULL,
    defender_runs INTEGER NOT NULL,
    defender_hash TEXT NOT NULL,
    attacker TEXT NOT NULL,
    attacker_runs INTEGER NOT NULL,
    attacker_hash TEXT NOT NULL,
    episodes INTEGER NOT NULL,
    outcome BLOB NOT NULL,
    length BLOB NOT NULL,
    defender_return BLOB NOT NULL,
    attacker_return BLOB NOT NULL,
    env_steps INTEGER NOT NULL,
    wall_s REAL NOT NULL,
    package_version TEXT NOT NULL,
    git_commit TEXT NOT NULL,
    hardware TEXT NOT NULL,
    timestamp TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS match_key ON matches (league_hash, scenario, config_hash, defender_hash, attacker_hash);
CREATE TABLE IF NOT EXISTS entries (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    name TEXT NOT NULL,
    kind TEXT NOT NULL,
    specs TEXT NOT NULL,
    timestamp TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS definitions (
    league_hash TEXT PRIMARY KEY,
    definition TEXT NOT NULL
);
"""

#: ``(league_hash, scenario, config_hash, defender_hash, attacker_hash)``.
MatchKey = tuple[str, str, str, str, str]


def _npy(a: NDArray[Any]) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(a), allow_pickle=False)
    return buf.getvalue()


def _from_npy(b: bytes) -> NDArray[Any]:
    return np.load(io.BytesIO(b), allow_pickle=False)  # type: ignore[no-any-return]


def package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("odg-env")
    except PackageNotFoundError:
        return "unknown"


def git_commit() -> str:
    """The commit of the source tree this package runs from (``"unknown"`` outside a git checkout)."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=10, check=False
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() if out.returncode == 0 and out.stdout.strip() else "unknown"


def hardware() -> str:
    return f"{platform.machine()} {platform.processor() or '?'} {os.cpu_count()} cpus, {platform.system()}"


@dataclass
class StoredMatch:
    """A row of ``matches``: the names and the :class:`MatchResult`."""

    scenario: str
    defender: str
    defender_runs: int
    defender_hash: str
    attacker: str
    attacker_runs: int
    attacker_hash: str
    result: MatchResult
    record: dict[str, Any]


class ResultsStore:
    """The SQLite results store at ``path`` (created on first use).

    Args:
        path: The database file.
    """

    def __init__(self, path: str | os.PathLike[str] = DEFAULT_STORE) -> None:
        self.path = Path(path)
        if self.path.parent and not self.path.parent.exists():
            raise ValueError(f"the store's folder {self.path.parent} does not exist")
        self._con = sqlite3.connect(self.path, timeout=60)
        cols = {r[1] for r in self._con.execute("PRAGMA table_info(matches)")}
        if "defender_run" in cols:
            self._con.close()
            raise ValueError(
                f"{self.path} was written by an earlier layout of the league (one match per pair of runs); "
                "start a new store (--store) and play the league again"
            )
        with self._con:
            self._con.executescript(SCHEMA)
        self._provenance = {
            "package_version": package_version(),
            "git_commit": git_commit(),
            "hardware": hardware(),
        }

    def close(self) -> None:
        self._con.close()

    def __enter__(self) -> ResultsStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ writing
    def add_definition(self, league_hash: str, definition_json: str) -> None:
        with self._con:
            self._con.execute(
                "INSERT OR IGNORE INTO definitions (league_hash, definition) VALUES (?, ?)",
                (league_hash, definition_json),
            )

    def add_entry(self, name: str, kind: str, specs: dict[str, list[str]]) -> None:
        """Record a submission (its name, kind and specs), append-only."""
        with self._con:
            self._con.execute(
                "INSERT INTO entries (name, kind, specs, timestamp) VALUES (?, ?, ?, ?)",
                (name, kind, json.dumps(specs, sort_keys=True), _now()),
            )

    def entries(self) -> dict[str, dict[str, Any]]:
        """The latest record of every submitted entry name: ``{name: {"kind", "specs"}}``."""
        out: dict[str, dict[str, Any]] = {}
        for name, kind, specs in self._con.execute("SELECT name, kind, specs FROM entries ORDER BY id"):
            out[name] = {"kind": kind, "specs": json.loads(specs)}
        return out

    def add_match(
        self,
        *,
        league: str,
        league_hash: str,
        scenario: str,
        env_id: str,
        env_version: int,
        config_hash: str,
        defender: tuple[str, int, str],
        attacker: tuple[str, int, str],
        result: MatchResult,
        wall_s: float,
    ) -> None:
        """Append one match (``defender``/``attacker``: ``(entry name, number of runs, side hash)``)."""
        with self._con:
            self._con.execute(
                "INSERT INTO matches (league, league_hash, scenario, env_id, env_version, config_hash, "
                "defender, defender_runs, defender_hash, attacker, attacker_runs, attacker_hash, episodes, "
                "outcome, length, defender_return, attacker_return, env_steps, wall_s, package_version, "
                "git_commit, hardware, timestamp) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, "
                "?, ?, ?, ?, ?, ?, ?)",
                (
                    league,
                    league_hash,
                    scenario,
                    env_id,
                    int(env_version),
                    config_hash,
                    *defender,
                    *attacker,
                    int(result.outcome.size),
                    _npy(result.outcome),
                    _npy(result.length),
                    _npy(result.defender_return),
                    _npy(result.attacker_return),
                    int(result.env_steps),
                    float(wall_s),
                    self._provenance["package_version"],
                    self._provenance["git_commit"],
                    self._provenance["hardware"],
                    _now(),
                ),
            )

    # ------------------------------------------------------------------ reading
    def keys(self, league_hash: str) -> set[MatchKey]:
        """The keys of the matches stored for a league definition."""
        rows = self._con.execute(
            "SELECT league_hash, scenario, config_hash, defender_hash, attacker_hash FROM matches "
            "WHERE league_hash = ?",
            (league_hash,),
        )
        return {tuple(r) for r in rows}  # type: ignore[misc]

    def count(self) -> int:
        return int(self._con.execute("SELECT COUNT(*) FROM matches").fetchone()[0])

    def matches(self, league_hash: str) -> Iterator[StoredMatch]:
        """Every stored match of a league definition, the newest row of each key, in insertion order."""
        rows = self._con.execute(
            "SELECT * FROM matches WHERE id IN (SELECT MAX(id) FROM matches WHERE league_hash = ? "
            "GROUP BY scenario, config_hash, defender_hash, attacker_hash) ORDER BY id",
            (league_hash,),
        )
        cols = [d[0] for d in rows.description]
        for row in rows:
            r = dict(zip(cols, row, strict=True))
            result = MatchResult(
                outcome=_from_npy(r.pop("outcome")),
                length=_from_npy(r.pop("length")),
                defender_return=_from_npy(r.pop("defender_return")),
                attacker_return=_from_npy(r.pop("attacker_return")),
                env_steps=int(r["env_steps"]),
            )
            yield StoredMatch(
                scenario=r["scenario"],
                defender=r["defender"],
                defender_runs=int(r["defender_runs"]),
                defender_hash=r["defender_hash"],
                attacker=r["attacker"],
                attacker_runs=int(r["attacker_runs"]),
                attacker_hash=r["attacker_hash"],
                result=result,
                record=r,
            )


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
