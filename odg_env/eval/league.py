"""The ODG league: every defender against every attacker on every scenario of a benchmark definition.

An :class:`Entry` is a named defender policy, attacker policy, or both, each given as one spec per
training seed (a *run*; several runs of one method are one entry, aggregated over seeds in the report).
A match is between two entries: the runs of a side share its episodes (episode ``e`` is played by run
``e mod S`` of a side of ``S`` runs; :func:`odg_env.eval.benchmark.play_match`), so a match costs the same
whatever the number of seeds, every run plays every ``S``-th world, and two entries are paired on every
world against the same opponent run. The entry's win rate is the mean of its runs' (each plays the same
number of worlds, up to one) and its per-run win rates feed the seed aggregates (IQM) of the report.
The league's population is the scripted anchors (``random``, ``zero``, ``scripted``), the reference
opponents shipped with the package (:mod:`odg_env.eval.opponents`) and the submissions. :func:`run_league`
plays every defender entry against every attacker entry on every scenario of the
:class:`~odg_env.eval.benchmark.LeagueDefinition` through the job runner of :mod:`odg_env.eval.jobs`,
appends each match to the :class:`~odg_env.eval.store.ResultsStore` as it finishes, and skips every match
whose key is stored already, so a new submission plays only the matches it adds.

A submission's spec is anything :func:`odg_env.eval.policy.resolve_policy` takes: ``"module:attr"``, an
``fa_maddpg`` run folder, a safe ``.npz`` weights file, an SB3 ``.zip`` (only with ``trust_pickle``);
``{preset}`` in a spec names a per-preset file. Every spec is *probed* when the entry is made: built for
every scenario and called once on real observations, and any failure is one error that explains the
interface (:data:`INTERFACE`).
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import pickle
import re
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from odg_env.config import ODGConfig
from odg_env.eval.benchmark import (
    ENV_ID,
    ENV_VERSION,
    LeagueDefinition,
    MatchResult,
    Scenario,
    config_hash,
    play_match,
    runs_of,
)
from odg_env.eval.jobs import run_jobs
from odg_env.eval.policy import PolicySpec, Team, UntrustedFileError, format_spec, resolve_policy
from odg_env.eval.store import ResultsStore, package_version

#: The scripted anchors of every league (entry name = anchor name).
ANCHORS: tuple[str, ...] = ("random", "zero", "scripted")

#: What a policy must do, quoted by every probe error.
INTERFACE = (
    "A team policy has act(obs) -> actions: obs is a float32 array (B, n_team, obs_dim) holding, for each "
    "of B worlds, the observations of the team's agents in global order (defenders first); each row is "
    "[own position relative to the target (2), own velocity (2), the other agents' positions relative to "
    "the target (2 each: teammates, then opponents; a frozen agent's entry is the sentinel (-1, -1))]; "
    "actions is an array (B, n_team, 2) of finite forces in [-1, 1]. odg_env.eval.scripted.TeamView "
    "(TeamPolicyBase.parse(obs)) unpacks the rows. Give the policy as an object with act, a factory "
    "module:attr(config, team) -> policy, a .npz of odg_env.eval.weights, an fa_maddpg run folder, or an "
    "SB3 .zip with trust_pickle; an optional reset(seed) is called before every match."
)


class SubmissionError(ValueError):
    """A submission that cannot play: a bad name, spec or policy (the message says how to fix it)."""


def _shipped_opponents() -> list[str]:
    from odg_env.eval.opponents import algorithms

    return algorithms()


def reserved_names() -> set[str]:
    """Names a submission may not take: the anchors and the shipped opponents (and their ``anchor:`` forms)."""
    names = set(ANCHORS) | set(_shipped_opponents())
    return names | {f"anchor:{n}" for n in names} | {f"opponent:{n}" for n in names}


@dataclass(frozen=True)
class Entry:
    """A named member of the league's population.

    Attributes:
        name: Unique name.
        kind: ``"anchor"``, ``"opponent"`` (shipped) or ``"submission"``.
        defender: Defender specs, one per run (training seed); empty if the entry has no defender.
        attacker: Attacker specs, one per run.
    """

    name: str
    kind: str
    defender: tuple[PolicySpec, ...] = ()
    attacker: tuple[PolicySpec, ...] = ()

    def specs(self, team: Team) -> tuple[PolicySpec, ...]:
        return self.defender if team == "defender" else self.attacker

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "kind": self.kind,
            "defender": [_spec_text(s) for s in self.defender],
            "attacker": [_spec_text(s) for s in self.attacker],
        }


def _spec_text(spec: PolicySpec) -> str:
    return spec if isinstance(spec, str) else f"<{type(spec).__qualname__} object>"


def _as_specs(value: PolicySpec | Sequence[PolicySpec] | None, what: str) -> tuple[PolicySpec, ...]:
    if value is None:
        return ()
    if isinstance(value, str) or callable(getattr(value, "act", None)):
        return (value,)  # type: ignore[return-value]
    if not isinstance(value, Sequence):
        raise TypeError(f"{what} must be a policy spec or a list of specs (one per seed), got {value!r}")
    out = tuple(value)
    for s in out:
        if not (isinstance(s, str) or callable(getattr(s, "act", None))):
            raise TypeError(f"{what} holds {s!r}, which is neither a spec string nor a policy object")
    return out


_NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,63}")


def anchor_entries() -> list[Entry]:
    return [Entry(a, "anchor", (a,), (a,)) for a in ANCHORS]


def opponent_entries(definition: LeagueDefinition | None = None) -> list[Entry]:
    """The shipped opponents (:mod:`odg_env.eval.opponents`) as entries of ``definition``'s league.

    An algorithm plays each team for which it ships a seed in every preset of the definition (default:
    ``odg-league-v0``), with those seeds as its runs.
    """
    from odg_env.eval.opponents import seeds

    presets = (definition or LeagueDefinition()).presets
    out = []
    for algo in _shipped_opponents():
        d, a = (
            tuple(f"opponent:{algo}-seed{s}" for s in seeds(algo, team, presets))
            for team in ("defender", "attacker")
        )
        if d or a:
            out.append(Entry(algo, "opponent", d, a))
    return out


def make_submission(
    name: str,
    defender: PolicySpec | Sequence[PolicySpec] | None = None,
    attacker: PolicySpec | Sequence[PolicySpec] | None = None,
    *,
    definition: LeagueDefinition | None = None,
    taken: Iterable[str] = (),
    trust_pickle: bool = False,
    probe: bool = True,
) -> Entry:
    """A checked submission: a unique name and at least one team, every spec probed on every scenario.

    Args:
        name: The entry's name (letters, digits, ``_ . + -``; not an anchor's or a shipped opponent's).
        defender, attacker: A spec or a list of specs (one per training seed) for each team played.
        definition: The scenarios to probe on (default: ``odg-league-v0``).
        taken: Names already in the league.
        trust_pickle: Allow SB3 ``.zip`` specs.
        probe: Probe the policies (turn off only for specs probed before).

    Raises:
        SubmissionError: for a bad or taken name, no team, or a policy that fails its probe.
    """
    if isinstance(name, str) and name in reserved_names():
        raise SubmissionError(f"submission name {name!r} is taken by an anchor or a shipped opponent")
    if not isinstance(name, str) or not _NAME_RE.fullmatch(name):
        raise SubmissionError(
            f"submission name must be 1-64 letters, digits or _ . + - (starting with a letter or digit), "
            f"got {name!r}"
        )
    if name in set(taken):
        raise SubmissionError(f"submission name {name!r} is taken by another submission")
    entry = Entry(name, "submission", _as_specs(defender, "defender"), _as_specs(attacker, "attacker"))
    if not entry.defender and not entry.attacker:
        raise SubmissionError(f"submission {name!r} gives neither a defender nor an attacker policy")
    if probe:
        probe_entry(entry, definition or LeagueDefinition(), trust_pickle=trust_pickle)
    return entry


def probe_entry(entry: Entry, definition: LeagueDefinition, *, trust_pickle: bool = False) -> None:
    """Build every spec of ``entry`` for every scenario and call it once on real observations.

    Raises:
        SubmissionError: naming the entry, team, run and scenario, with the error and :data:`INTERFACE`.
    """
    from odg_env.sim import BatchedODG

    for scenario in definition.scenarios:
        config = scenario.config()
        sim = BatchedODG(config, 2)
        obs = np.asarray(sim.reset(seed=0), dtype=np.float32)
        for team in ("defender", "attacker"):
            rows = slice(0, config.n_defenders) if team == "defender" else slice(config.n_defenders, None)
            n_team = rows.stop - rows.start if rows.stop else config.n_attackers
            for run, spec in enumerate(entry.specs(team)):  # type: ignore[arg-type]
                where = f"{entry.name!r} {team} run {run} ({_spec_text(spec)}) on {scenario.name}"
                try:
                    policy = resolve_policy(spec, config, team, seed=0, trust_pickle=trust_pickle)  # type: ignore[arg-type]
                    reset = getattr(policy, "reset", None)
                    if callable(reset):
                        reset(0)
                    out = np.asarray(policy.act(obs[:, rows].copy()), dtype=np.float32)
                except UntrustedFileError as err:
                    raise SubmissionError(f"submission {where}: {err}") from None
                except Exception as err:
                    raise SubmissionError(
                        f"submission {where} failed: {type(err).__name__}: {err}. {INTERFACE}"
                    ) from None
                want = (2, n_team, 2)
                if out.shape != want or not np.isfinite(out).all():
                    got = f"shape {out.shape}" if out.shape != want else "non-finite actions"
                    raise SubmissionError(
                        f"submission {where}: given obs of shape {obs[:, rows].shape} it returned {got}, "
                        f"expected finite actions of shape {want}. {INTERFACE}"
                    )


def policy_hash(spec: PolicySpec, scenario: Scenario, team: Team) -> str:
    """A content hash of the policy a spec gives on a scenario (16 hex digits).

    Files (``.npz``, ``.zip``, shipped opponents, run folders) hash their bytes; an anchor hashes its name
    and the package version; a policy object hashes its pickle. ``module:attr`` hashes the spec, the
    module's source file *and* the policy's behaviour (:func:`behaviour_fingerprint`: its actions on a
    fixed, seeded probe batch of the scenario's observations), because a module may import other files
    or load weights, which its source does not show: a change of behaviour is a new policy, played
    again, while a change that leaves every probe action the same (a comment, a file's metadata) keeps
    the hash. A policy whose probe actions are not reproducible after ``reset(seed)`` gets a new hash
    every time, so its matches are never reused.
    """
    from odg_env.eval.scripted import POLICY_NAMES

    h = hashlib.sha256(team.encode())
    if not isinstance(spec, str):
        h.update(b"object:" + type(spec).__qualname__.encode())
        try:
            h.update(pickle.dumps(spec))
        except Exception:
            h.update(str(id(spec)).encode())
        return h.hexdigest()[:16]
    if spec in POLICY_NAMES:
        h.update(f"anchor:{spec}:{package_version()}".encode())
        return h.hexdigest()[:16]
    config = scenario.config()
    text = format_spec(spec, config) if "{" in spec else spec
    files: list[Path] = []
    if text.startswith("opponent:"):
        from odg_env.eval.opponents import opponent_path

        files = [opponent_path(text.removeprefix("opponent:"), config, team)]
    elif os.path.isdir(text):
        d = Path(text)
        files = [d / "policy.npz"] if (d / "policy.npz").exists() else [d / "checkpoint.pt"]
    elif text.lower().endswith((".npz", ".zip")):
        files = [Path(text)]
    elif ":" in text:
        mod = text.split(":", 1)[0]
        found = importlib.util.find_spec(mod)
        if found is not None and found.origin and os.path.isfile(found.origin):
            files = [Path(found.origin)]
        h.update(text.encode())
        h.update(b"behaviour:" + behaviour_fingerprint(spec, config, team))
    for f in files:
        h.update(f.read_bytes())
    if not files:
        h.update(text.encode())
    return h.hexdigest()[:16]


#: The probe batch of :func:`behaviour_fingerprint`: worlds, steps of seeded random play, seed.
FINGERPRINT_PROBE: tuple[int, int, int] = (16, 8, 20231212)


def probe_observations(config: ODGConfig, team: Team) -> NDArray[np.float32]:
    """A fixed batch of ``team``'s observations: the reset and the first steps of seeded random play.

    :data:`FINGERPRINT_PROBE` ``(worlds, steps, seed)``: ``worlds`` worlds reset from ``seed`` and
    stepped with uniform random actions of ``numpy.random.default_rng(seed)`` (an ended world keeps its
    last observation), every step's observations stacked: ``(worlds * (steps + 1), n_team, obs_dim)`` (frozen agents included).
    """
    from odg_env.eval.policy import team_rows
    from odg_env.sim import BatchedODG

    worlds, steps, seed = FINGERPRINT_PROBE
    sim = BatchedODG(config, worlds)
    rng = np.random.default_rng(seed)
    obs = [np.asarray(sim.reset(seed=seed), dtype=np.float32)]
    for _ in range(steps):
        actions = rng.uniform(-1.0, 1.0, (worlds, config.n_agents, 2))
        running = np.asarray(sim.outcome) == 0  # an ended world keeps its last observation
        out = sim.step(actions, active=running) if running.any() else None
        obs.append(np.asarray(obs[-1] if out is None else out.obs, dtype=np.float32))
    return np.concatenate(obs)[:, team_rows(config, team)].copy()


def behaviour_fingerprint(spec: PolicySpec, config: ODGConfig, team: Team) -> bytes:
    """SHA-256 of the policy's float32 actions on :func:`probe_observations` after ``reset(0)``.

    A policy that fails to build or act gets the fingerprint of its error's type (the match then
    reports the error itself).
    """
    try:
        policy = resolve_policy(spec, config, team, seed=0)
        reset = getattr(policy, "reset", None)
        if callable(reset):
            reset(0)
        actions = np.ascontiguousarray(policy.act(probe_observations(config, team)), dtype=np.float32)
    except Exception as err:
        return f"error:{type(err).__name__}".encode()
    return hashlib.sha256(actions.tobytes()).digest()


def entry_hash(specs: Sequence[PolicySpec], scenario: Scenario, team: Team) -> str:
    """The hash of one side of a match: its run's :func:`policy_hash`, or for several runs the hash of
    their hashes in run order (a changed, added or reordered run is a new side, played again)."""
    hashes = [policy_hash(s, scenario, team) for s in specs]
    if len(hashes) == 1:
        return hashes[0]
    return hashlib.sha256(("runs:" + ",".join(hashes)).encode()).hexdigest()[:16]


@dataclass(frozen=True)
class MatchJob:
    """One match for a worker: picklable, self-contained (each side a tuple of specs, one per run)."""

    definition: dict[str, Any]
    scenario: str
    defender: tuple[PolicySpec, ...]
    attacker: tuple[PolicySpec, ...]
    trust_pickle: bool = False
    names: tuple[str, str] = ("defender", "attacker")
    #: The submitting process's ``sys.path``, so that a worker imports ``module:attr`` specs alike.
    sys_path: tuple[str, ...] = ()


def play_job(job: MatchJob) -> tuple[MatchResult, float]:
    """Resolve the two policies and play the match; a top-level function for the job runner."""
    t0 = time.perf_counter()
    for folder in reversed(job.sys_path):
        if folder not in sys.path:
            sys.path.insert(0, folder)
    definition = LeagueDefinition.from_dict(job.definition)
    scenario = Scenario.parse(job.scenario)
    config = scenario.config()
    d = [resolve_policy(s, config, "defender", trust_pickle=job.trust_pickle) for s in job.defender]
    a = [resolve_policy(s, config, "attacker", trust_pickle=job.trust_pickle) for s in job.attacker]
    result = play_match(d, a, definition, scenario, names=job.names)
    return result, time.perf_counter() - t0


@dataclass
class LeagueRun:
    """What :func:`run_league` did: matches played now and those found in the store."""

    played: int = 0
    skipped: int = 0
    env_steps: int = 0
    wall_s: float = 0.0
    #: ``(scenario, defender entry, attacker entry)`` of every match played now.
    matches: list[tuple[str, str, str]] = field(default_factory=list)


def population(
    submissions: Sequence[Entry] = (),
    *,
    opponents: bool = True,
    definition: LeagueDefinition | None = None,
) -> list[Entry]:
    """Anchors, then shipped opponents of ``definition`` (unless ``opponents`` is false), then ``submissions``.

    Raises:
        SubmissionError: for a duplicate name.
    """
    entries = anchor_entries() + (opponent_entries(definition) if opponents else []) + list(submissions)
    seen: set[str] = set()
    for e in entries:
        if e.name in seen:
            raise SubmissionError(f"two entries are named {e.name!r}")
        seen.add(e.name)
    return entries


def run_league(
    entries: Sequence[Entry],
    store: ResultsStore,
    definition: LeagueDefinition | None = None,
    *,
    backend: str = "process",
    workers: int = 2,
    ray_address: str | None = None,
    trust_pickle: bool = False,
    progress: Callable[[str], None] | None = None,
) -> LeagueRun:
    """Play every match of ``entries`` on ``definition`` that ``store`` lacks; append each as it ends.

    Args:
        entries: The population (see :func:`population`).
        store: The results store.
        definition: The benchmark (default ``odg-league-v0``).
        backend, workers, ray_address: The job runner's (:func:`odg_env.eval.jobs.run_jobs`).
        trust_pickle: Allow SB3 ``.zip`` specs.
        progress: Called with one line per finished match.
    """
    definition = definition or LeagueDefinition()
    store.add_definition(definition.hash, definition.to_json())
    have = store.keys(definition.hash)
    todo: list[tuple[MatchJob, tuple[Any, ...]]] = []
    run = LeagueRun()
    for scenario in definition.scenarios:
        chash = config_hash(scenario.config())
        defenders = [(e.name, e.defender) for e in entries if e.defender]
        attackers = [(e.name, e.attacker) for e in entries if e.attacker]
        d_hash = {n: entry_hash(s, scenario, "defender") for n, s in defenders}
        a_hash = {n: entry_hash(s, scenario, "attacker") for n, s in attackers}
        for dn, ds in defenders:
            for an, as_ in attackers:
                key = (definition.hash, scenario.name, chash, d_hash[dn], a_hash[an])
                if key in have:
                    run.skipped += 1
                    continue
                have.add(key)
                job = MatchJob(
                    definition.to_dict(),
                    scenario.name,
                    tuple(ds),
                    tuple(as_),
                    trust_pickle,
                    (f"defender {dn}", f"attacker {an}"),
                    tuple(sys.path),
                )
                meta = (scenario.name, chash, (dn, len(ds), d_hash[dn]), (an, len(as_), a_hash[an]))
                todo.append((job, meta))
    t0 = time.perf_counter()
    for i, (result, wall) in run_jobs(
        play_job, [j for j, _ in todo], backend=backend, workers=workers, ray_address=ray_address
    ):
        scenario_name, chash, d, a = todo[i][1]
        store.add_match(
            league=definition.name,
            league_hash=definition.hash,
            scenario=scenario_name,
            env_id=ENV_ID,
            env_version=ENV_VERSION,
            config_hash=chash,
            defender=d,
            attacker=a,
            result=result,
            wall_s=wall,
        )
        run.played += 1
        run.env_steps += result.env_steps
        run.matches.append((scenario_name, d[0], a[0]))
        if progress is not None:
            progress(f"[{run.played}/{len(todo)}] {scenario_name}: {d[0]} vs {a[0]} ({wall:.1f} s)")
    run.wall_s = time.perf_counter() - t0
    return run


@dataclass
class CrossPlay:
    """The full cross-play matrix of a population on a definition, read from the store.

    ``results[scenario][(defender, attacker)]`` is the match's :class:`MatchResult` (every episode of the
    definition; episode ``e`` played by run ``e mod S`` of a side of ``S`` runs, :meth:`run_mask`).
    """

    definition: LeagueDefinition
    entries: list[Entry]
    results: dict[str, dict[tuple[str, str], MatchResult]]

    def defenders(self) -> list[Entry]:
        return [e for e in self.entries if e.defender]

    def attackers(self) -> list[Entry]:
        return [e for e in self.entries if e.attacker]

    def runs(self, name: str, team: Team) -> int:
        """The number of runs of entry ``name`` for ``team``."""
        return len(next(e for e in self.entries if e.name == name).specs(team))

    def run_mask(self, name: str, team: Team, run: int, episodes: int) -> NDArray[np.bool_]:
        """Which of episodes ``0 .. episodes - 1`` run ``run`` of entry ``name`` plays."""
        return runs_of(np.arange(episodes), self.runs(name, team)) == run

    def missing(self) -> int:
        n = 0
        for s in self.definition.scenarios:
            got = self.results.get(s.name, {})
            n += sum((d.name, a.name) not in got for d in self.defenders() for a in self.attackers())
        return n


def cross_play(
    entries: Sequence[Entry], store: ResultsStore, definition: LeagueDefinition | None = None
) -> CrossPlay:
    """The stored matches between ``entries`` (matched by side hash: a changed file is not reused)."""
    definition = definition or LeagueDefinition()
    # Entries whose sides hash alike (the same files under two names) share their matches.
    wanted: dict[tuple[str, str, str], list[str]] = {}
    for scenario in definition.scenarios:
        for e in entries:
            for team in ("defender", "attacker"):
                specs = e.specs(team)  # type: ignore[arg-type]
                if specs:
                    key = (scenario.name, team, entry_hash(specs, scenario, team))  # type: ignore[arg-type]
                    wanted.setdefault(key, []).append(e.name)
    results: dict[str, dict[tuple[str, str], MatchResult]] = {s.name: {} for s in definition.scenarios}
    for m in store.matches(definition.hash):
        if m.scenario not in results:
            continue
        for dn in wanted.get((m.scenario, "defender", m.defender_hash), []):
            for an in wanted.get((m.scenario, "attacker", m.attacker_hash), []):
                results[m.scenario][(dn, an)] = m.result
    return CrossPlay(definition, list(entries), results)
