"""The league's benchmark definition (``odg-league-v0``) and the play of one match on it.

A :class:`LeagueDefinition` fixes everything that decides a league's numbers: the scenarios (the paper's
four presets x both crash modes), the episodes per match, the league seed and the seed scheme. It is
frozen and versioned, and its JSON form (:meth:`LeagueDefinition.to_json`) and hash are recorded with
every match of the results store.

**Seed scheme.** Episode ``e`` of scenario ``(preset, crash_mode)`` spawns from its own stream,
``numpy.random.default_rng(SeedSequence(entropy=seed, spawn_key=(0, p, m, e)))`` with ``p`` the preset's
index in :data:`odg_env.config.PRESETS` and ``m`` the crash mode's in :data:`odg_env.config.CRASH_MODES`:
the ``e``-th child of the ``m``-th child of the ``p``-th child of the first child of
``SeedSequence(seed)`` (``SeedSequence.spawn`` gives the same streams). The streams never overlap (unlike
``seed + k``), the scenario's episodes do not depend on which other scenarios the definition holds, and
episode ``e`` is the same world for every match of a scenario, so that two policies are *paired* on the
same worlds. The policies of a match get ``reset(seed)`` with a seed of the same tree
(``spawn_key=(1, p, m, team)``; run ``r > 0`` of a team of several runs: ``(1, p, m, team, r)``).

**Runs.** A side of a match may be several policies, the *runs* (training seeds) of one entry: episode
``e`` is played by run ``e mod S`` of a side of ``S`` runs, whoever the opponent is. Each run thus plays
every ``S``-th world of the scenario, all runs of an entry together play the definition's episodes once
(a match costs the same whatever the number of seeds), and two entries are paired on every world
against the same opponent run. Each run is called once per step, on the rows of the worlds it plays.

**Batch size.** A match plays ``episodes`` episodes, ``num_worlds`` at a time, starting the next episode
index in a world as soon as its episode ends. Each episode's spawn comes from its own stream, so the batch
size changes no episode of a policy that acts on each world's observations alone (every anchor but
``random``, every MLP); a policy that draws random numbers for the whole batch sees them in a
batch-dependent order, which is why ``num_worlds`` is part of the definition.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from odg_env.config import CRASH_MODES, PRESETS, ODGConfig
from odg_env.eval.metrics import summarize
from odg_env.eval.policy import Policy, check_policy_output

#: Name of the current benchmark definition.
LEAGUE_NAME = "odg-league-v0"
#: The simulator's env id and version the league records (the ``odg_v0`` environment of the package).
ENV_ID = "odg"
ENV_VERSION = 0


#: The initial states of the episode streams by ``(seed, preset index, mode index, episodes)``.
_STREAMS: dict[tuple[int, int, int, int], list[dict[str, Any]]] = {}
#: Each thread's pool of generators for ``episode_streams(reuse=True)``.
_POOL = threading.local()


def _check_int(name: str, value: Any, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or int(value) < lo:
        raise ValueError(f"{name} must be an int >= {lo}, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class Scenario:
    """One game of a league: a preset and a crash mode."""

    preset: str
    crash_mode: str

    @property
    def name(self) -> str:
        return f"{self.preset}-{self.crash_mode}"

    @property
    def key(self) -> tuple[int, int]:
        """``(preset index, crash mode index)``: the scenario's branch of the seed tree."""
        return list(PRESETS).index(self.preset), CRASH_MODES.index(self.crash_mode)

    def config(self) -> ODGConfig:
        return ODGConfig.from_kwargs(preset=self.preset, crash_mode=self.crash_mode)

    @classmethod
    def parse(cls, name: str) -> Scenario:
        """``"3v4-freeze"`` -> ``Scenario("3v4", "freeze")``."""
        preset, _, mode = str(name).partition("-")
        if preset not in PRESETS or mode not in CRASH_MODES:
            raise ValueError(
                f"scenario must be '<preset>-<crash mode>' with a preset of {sorted(PRESETS)} and a crash "
                f"mode of {CRASH_MODES}, got {name!r}"
            )
        return cls(preset, mode)


@dataclass(frozen=True)
class LeagueDefinition:
    """A versioned benchmark definition (the default is ``odg-league-v0`` itself).

    Attributes:
        name: The definition's name; a definition with other values is a different benchmark and should
            get another name.
        presets: Presets of :data:`odg_env.config.PRESETS` played.
        crash_modes: Crash modes played.
        episodes: Episodes per match (each defender against each attacker on each scenario).
        seed: The league seed, the root of the seed tree (see the module docs).
        num_worlds: Episodes played at once.
    """

    name: str = LEAGUE_NAME
    presets: tuple[str, ...] = tuple(PRESETS)
    crash_modes: tuple[str, ...] = CRASH_MODES
    episodes: int = 1000
    seed: int = 20230704
    num_worlds: int = 500

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name must be a non-empty string, got {self.name!r}")
        presets, modes = tuple(self.presets), tuple(self.crash_modes)
        for what, vals, allowed in (
            ("presets", presets, tuple(PRESETS)),
            ("crash_modes", modes, CRASH_MODES),
        ):
            bad = [v for v in vals if v not in allowed]
            if bad or not vals or len(set(vals)) != len(vals):
                raise ValueError(f"{what} must be distinct values of {allowed}, got {list(vals)!r}")
        object.__setattr__(self, "presets", presets)
        object.__setattr__(self, "crash_modes", modes)
        _check_int("episodes", self.episodes, 1)
        _check_int("seed", self.seed, 0)
        _check_int("num_worlds", self.num_worlds, 1)

    @property
    def scenarios(self) -> tuple[Scenario, ...]:
        return tuple(Scenario(p, m) for p in self.presets for m in self.crash_modes)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["presets"], d["crash_modes"] = list(self.presets), list(self.crash_modes)
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))

    @property
    def hash(self) -> str:
        """First 16 hex digits of the SHA-256 of :meth:`to_json`."""
        return hashlib.sha256(self.to_json().encode()).hexdigest()[:16]

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> LeagueDefinition:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"unknown league definition fields {unknown}; valid fields are {sorted(names)}")
        d = dict(data)
        for k in ("presets", "crash_modes"):
            if k in d:
                d[k] = tuple(d[k])
        return cls(**d)

    @classmethod
    def from_json(cls, text: str) -> LeagueDefinition:
        data = json.loads(text)
        if not isinstance(data, dict):
            raise ValueError("a league definition is a JSON object")
        return cls.from_dict(data)

    def episode_streams(
        self, scenario: Scenario, episodes: int | None = None, *, reuse: bool = False
    ) -> list[np.random.Generator]:
        """The spawn streams of the scenario's episodes ``0 .. episodes - 1`` (default: all).

        Args:
            scenario: The scenario.
            episodes: How many (default: the definition's).
            reuse: Set the states of this thread's pooled generators instead of building new ones (8x
                cheaper, the same streams); they are valid only until the next ``reuse`` call of the
                thread (what :func:`play_match` does, one match at a time).
        """
        p, m = scenario.key
        n = self.episodes if episodes is None else episodes
        key = (self.seed, p, m, n)
        states = _STREAMS.get(key)
        if states is None:  # hashing the seed sequences costs twice as much as loading the states
            states = [
                dict(np.random.PCG64(np.random.SeedSequence(entropy=self.seed, spawn_key=(0, p, m, e))).state)
                for e in range(n)
            ]
            if len(_STREAMS) >= 16:
                _STREAMS.pop(next(iter(_STREAMS)))
            _STREAMS[key] = states
        if reuse:
            pool: list[np.random.Generator] = getattr(_POOL, "generators", [])
            _POOL.generators = pool
            pool.extend(np.random.Generator(np.random.PCG64(0)) for _ in range(len(states) - len(pool)))
            for g, st in zip(pool, states, strict=False):
                g.bit_generator.state = st
            return pool[: len(states)]
        out = []
        for st in states:
            bg = np.random.PCG64(0)
            bg.state = st  # type: ignore[assignment]
            out.append(np.random.Generator(bg))
        return out

    def policy_seed(self, scenario: Scenario, team: str, run: int = 0) -> int:
        """The ``reset(seed)`` of the scenario's policies of ``team`` (of its run ``run``)."""
        p, m = scenario.key
        key: tuple[int, ...] = (1, p, m, 0 if team == "defender" else 1)
        ss = np.random.SeedSequence(entropy=self.seed, spawn_key=key + ((run,) if run else ()))
        return int(ss.generate_state(1, np.uint32)[0])


def config_hash(config: ODGConfig) -> str:
    """First 16 hex digits of the SHA-256 of the config's sorted JSON."""
    return hashlib.sha256(json.dumps(config.to_dict(), sort_keys=True).encode()).hexdigest()[:16]


@dataclass
class MatchResult:
    """Per-episode records of one match, in episode-index order (episode ``e`` is world stream ``e``).

    Attributes:
        outcome: ``(E,)`` int8 outcome codes (:data:`odg_env.sim.state.OUTCOMES`).
        length: ``(E,)`` int32 steps.
        defender_return, attacker_return: ``(E,)`` float64 per-agent team returns.
        env_steps: World-steps simulated.
    """

    outcome: NDArray[np.int8]
    length: NDArray[np.int32]
    defender_return: NDArray[np.float64]
    attacker_return: NDArray[np.float64]
    env_steps: int

    def summary(self, config: ODGConfig) -> dict[str, Any]:
        """:func:`odg_env.eval.metrics.summarize` of the match."""
        return summarize(
            self.outcome,
            self.length,
            self.defender_return,
            self.attacker_return,
            config.n_defenders,
            config.n_attackers,
        )

    def equals(self, other: MatchResult) -> bool:
        """Bitwise equality of every per-episode array."""
        return all(
            np.array_equal(getattr(self, k), getattr(other, k))
            for k in ("outcome", "length", "defender_return", "attacker_return")
        )


def runs_of(episodes: NDArray[np.integer[Any]] | int, runs: int) -> NDArray[np.intp]:
    """The run (of a side of ``runs`` runs) that plays each episode index: ``episode mod runs``."""
    return np.asarray(episodes, dtype=np.intp) % _check_int("runs", runs, 1)


def _as_runs(side: Policy | Sequence[Policy], what: str) -> list[Policy]:
    runs = [side] if callable(getattr(side, "act", None)) else list(side)  # type: ignore[arg-type]
    if not runs:
        raise ValueError(f"{what} must be a policy or a non-empty list of policies (one per run)")
    return runs  # type: ignore[return-value]


def play_match(
    defenders: Policy | Sequence[Policy],
    attackers: Policy | Sequence[Policy],
    definition: LeagueDefinition,
    scenario: Scenario,
    *,
    episodes: int | None = None,
    num_worlds: int | None = None,
    names: tuple[str, str] = ("defender policy", "attacker policy"),
) -> MatchResult:
    """Play the scenario's episodes ``0 .. episodes - 1`` between two team policies.

    Args:
        defenders, attackers: Team policies (resolved; see :func:`odg_env.eval.policy.resolve_policy`),
            or a list of policies each, the runs of a side: episode ``e`` is played by run
            ``e mod len(runs)`` (see the module docs).
        definition: The benchmark definition (seed tree, episodes, batch size).
        scenario: The scenario played.
        episodes: Episodes to play (default: the definition's).
        num_worlds: Episodes at once (default: the definition's; see the module docs).
        names: How error messages name the two sides.
    """
    from odg_env.sim import BatchedODG

    config = scenario.config()
    n_ep = definition.episodes if episodes is None else _check_int("episodes", episodes, 1)
    b = min(definition.num_worlds if num_worlds is None else _check_int("num_worlds", num_worlds, 1), n_ep)
    nd, na = config.n_defenders, config.n_attackers
    sides = (_as_runs(defenders, "defenders"), _as_runs(attackers, "attackers"))
    for runs, team in zip(sides, ("defender", "attacker"), strict=True):
        for r, pol in enumerate(runs):
            reset = getattr(pol, "reset", None)
            if callable(reset):
                reset(definition.policy_seed(scenario, team, r))
    streams = definition.episode_streams(scenario, n_ep, reuse=True)
    sim = BatchedODG(config, b)
    obs = sim.reset(generators=streams[:b])
    episode_of = np.arange(b)  # the episode index each world plays
    running = np.ones(b, dtype=bool)
    started = b
    outcome = np.zeros(n_ep, dtype=np.int8)
    length = np.zeros(n_ep, dtype=np.int32)
    d_ret, a_ret = np.zeros(n_ep), np.zeros(n_ep)
    ret = np.zeros((b, 2))
    actions = np.zeros((b, nd + na, 2))
    cols = (slice(0, nd), slice(nd, nd + na))
    env_steps = 0
    while running.any():
        for runs, c, n, who in zip(sides, cols, (nd, na), names, strict=True):
            if len(runs) == 1:
                actions[:, c] = check_policy_output(runs[0].act(obs[:, c]), (b, n, 2), who)
                continue
            run_of = runs_of(episode_of, len(runs))
            for r, pol in enumerate(runs):
                rows = np.flatnonzero(run_of == r)
                if rows.size:
                    out_r = pol.act(obs[rows, c])
                    actions[rows, c] = check_policy_output(out_r, (rows.size, n, 2), f"{who} run {r}")
        all_running = bool(running.all())
        out = sim.step(actions, active=None if all_running else running)
        env_steps += int(running.sum())
        ret[:, 0] += out.rewards[:, :nd].sum(axis=1) / nd
        ret[:, 1] += out.rewards[:, nd:].sum(axis=1) / na
        ended = (np.asarray(out.outcome) != 0) & running
        obs = out.obs
        if not ended.any():
            continue
        idx = np.flatnonzero(ended)
        eps = episode_of[idx]
        outcome[eps] = np.asarray(out.outcome)[idx]
        length[eps] = np.asarray(sim.steps)[idx]
        d_ret[eps], a_ret[eps] = ret[idx, 0], ret[idx, 1]
        ret[idx] = 0.0
        restart = idx[: max(0, min(len(idx), n_ep - started))]
        running[idx] = False
        if len(restart):
            mask = np.zeros(b, dtype=bool)
            mask[restart] = True
            # reset() takes the generators in batch order of the selected worlds
            new_eps = np.arange(started, started + len(restart))
            episode_of[restart] = new_eps
            obs = sim.reset(mask=mask, generators=[streams[e] for e in new_eps])
            running[restart] = True
            started += len(restart)
    return MatchResult(outcome, length, d_ret, a_ret, env_steps)
