"""The league: benchmark definition and seed scheme, metrics, submissions, store, job runner, outputs, CLI."""

from __future__ import annotations

import dataclasses
import itertools
import json
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from odg_env.config import ODGConfig
from odg_env.eval import metrics
from odg_env.eval.benchmark import LeagueDefinition, Scenario, play_match
from odg_env.eval.league import (
    INTERFACE,
    SubmissionError,
    cross_play,
    make_submission,
    population,
    run_league,
)
from odg_env.eval.policy import resolve_policy
from odg_env.eval.report import summarize_league, to_html, to_markdown, to_marl_eval
from odg_env.eval.store import ResultsStore
from odg_env.eval.weights import load_mlp_policy
from odg_env.sim import BatchedODG

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
TINY = LeagueDefinition(presets=("3v3",), crash_modes=("freeze",), episodes=12, num_worlds=12)


@pytest.fixture
def examples_path(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(EXAMPLES))


# ---------------------------------------------------------------------- definition and seeds
def test_definition_is_the_papers_grid_and_round_trips_through_json() -> None:
    d = LeagueDefinition()
    assert d.name == "odg-league-v0"
    assert [s.name for s in d.scenarios] == [
        f"{p}-{m}" for p in ("3v3", "3v4", "3v5", "4v3") for m in ("freeze", "continue")
    ]
    again = LeagueDefinition.from_json(d.to_json())
    assert again == d and again.hash == d.hash
    assert dataclasses.replace(d, episodes=999).hash != d.hash
    with pytest.raises(dataclasses.FrozenInstanceError):
        d.episodes = 3  # type: ignore[misc]


@pytest.mark.parametrize(
    "field,value",
    [("episodes", 0), ("presets", ("9v9",)), ("crash_modes", ()), ("seed", -1), ("num_worlds", True)],
)
def test_definition_refuses_bad_values(field: str, value: Any) -> None:
    with pytest.raises(ValueError, match=field):
        LeagueDefinition(**{field: value})


def test_episode_streams_are_the_seed_sequence_spawn_tree_and_do_not_overlap() -> None:
    d = LeagueDefinition(seed=7)
    s = Scenario("3v5", "continue")  # preset index 2, crash mode index 1
    tree = np.random.SeedSequence(7).spawn(1)[0].spawn(3)[2].spawn(2)[1].spawn(4)
    for g, ss in zip(d.episode_streams(s, 4), tree, strict=True):
        assert g.random(3).tolist() == np.random.default_rng(ss).random(3).tolist()
    # a scenario's worlds do not depend on what else the definition plays
    alone = LeagueDefinition(seed=7, presets=("3v5",), crash_modes=("continue",))
    assert alone.episode_streams(s, 2)[1].random() == d.episode_streams(s, 2)[1].random()
    # different episodes and scenarios draw different numbers (seed + k replays shared a stream)
    firsts = [g.random() for sc in d.scenarios for g in d.episode_streams(sc, 50)]
    assert len(set(firsts)) == len(firsts)


def test_pooled_episode_streams_are_the_fresh_streams() -> None:
    d = LeagueDefinition(episodes=6)
    s = Scenario("3v3", "freeze")
    fresh = [g.random(3) for g in d.episode_streams(s)]
    other = d.episode_streams(Scenario("3v5", "continue"), reuse=True)  # the pool, used and advanced
    [g.random(11) for g in other]
    pooled = d.episode_streams(s, reuse=True)
    assert pooled[0] is other[0]  # the same objects, new states
    assert all(np.array_equal(a, g.random(3)) for a, g in zip(fresh, pooled, strict=True))


def test_episodes_do_not_depend_on_the_batch_size() -> None:
    d = LeagueDefinition(episodes=30)
    s = Scenario("3v4", "freeze")
    c = s.config()
    for dspec, aspec in (("opponent:masked", "opponent:maddpg"), ("opponent:fa_maddpg", "scripted")):
        runs = [
            play_match(
                resolve_policy(dspec, c, "defender"),
                resolve_policy(aspec, c, "attacker"),
                d,
                s,
                num_worlds=nw,
            )
            for nw in (1, 7, 30)
        ]
        assert all(runs[0].equals(r) for r in runs[1:]), (dspec, aspec)
        assert runs[0].outcome.shape == (30,) and (runs[0].outcome > 0).all()


def test_the_runs_of_a_side_share_its_episodes() -> None:
    """Episode e of a side of S runs is run e mod S's episode e, as if that run had played alone."""
    d = LeagueDefinition(episodes=12, num_worlds=5)
    s = Scenario("3v4", "continue")
    c = s.config()
    d_specs = ["opponent:masked", "scripted", "opponent:fa_maddpg"]
    a_specs = ["opponent:maddpg", "scripted"]
    both = play_match(
        [resolve_policy(x, c, "defender") for x in d_specs],
        [resolve_policy(x, c, "attacker") for x in a_specs],
        d,
        s,
    )
    e = np.arange(12)
    for i, ds in enumerate(d_specs):
        for j, as_ in enumerate(a_specs):
            alone = play_match(resolve_policy(ds, c, "defender"), resolve_policy(as_, c, "attacker"), d, s)
            sel = (e % 3 == i) & (e % 2 == j)
            assert sel.sum() == 2
            for k in ("outcome", "length", "defender_return", "attacker_return"):
                assert np.array_equal(getattr(both, k)[sel], getattr(alone, k)[sel]), (ds, as_, k)
            # the runs play differently, so the check is not vacuous
            assert not np.array_equal(both.defender_return, alone.defender_return)
    with pytest.raises(ValueError, match="attackers"):
        play_match(resolve_policy("zero", c, "defender"), [], d, s)


def test_episode_e_starts_from_the_same_world_whoever_plays() -> None:
    d = LeagueDefinition(episodes=5)
    s = Scenario("3v3", "freeze")
    sim = BatchedODG(s.config(), 5)
    first = sim.reset(generators=d.episode_streams(s))
    again = BatchedODG(s.config(), 5).reset(generators=d.episode_streams(s))
    assert np.array_equal(first, again)
    # zero defenders vs zero attackers never touch: every episode is a timeout of the full length
    r = play_match(
        resolve_policy("zero", s.config(), "defender"), resolve_policy("zero", s.config(), "attacker"), d, s
    )
    assert (r.outcome == 3).all() and (r.length == s.config().max_cycles).all()


# ---------------------------------------------------------------------- metrics
def test_metrics_have_one_definition() -> None:
    out = metrics.summarize(
        ["attackers_win", "defenders_win", "timeout", "attackers_win"],
        [3, 5, 25, 7],
        [-1.0, 2.0, 0.0, -3.0],
        [4.0, -6.0, 0.0, 2.0],
        n_defenders=3,
        n_attackers=1,
    )
    assert out["attackers_win_rate"] == 0.5 and out["defenders_win_rate"] == 0.25
    assert out["timeout_rate"] == 0.25 and out["completion_rate"] == 0.75
    # per episode (3 * d + 1 * a) / 4 = 0.25, 0, 0, -1.75 -> mean -0.375
    assert out["average_reward"] == pytest.approx(-0.375)
    assert out["length"] == 10.0
    assert metrics.team_win_rate([1, 2, 2, 3], "defender") == 0.5
    with pytest.raises(ValueError, match="draw"):
        metrics.outcome_codes(["draw"])
    # No episode (an evaluation shorter than one): an empty list, which numpy makes float64.
    none = metrics.outcome_codes([])
    assert none.dtype == np.int8 and none.shape == (0,)
    with pytest.raises(TypeError, match="float64"):
        metrics.outcome_codes([1.0])


# ---------------------------------------------------------------------- shipped opponents
def test_shipped_opponents_act_like_the_trained_runs() -> None:
    from odg_env.eval.opponents import OPPONENTS_DIR, algorithms

    assert {"fa_maddpg", "maddpg", "masked"} <= set(algorithms())
    assert sum(p.stat().st_size for p in OPPONENTS_DIR.glob("*.npz")) < 10 * 2**20  # package data
    c = ODGConfig.from_kwargs(preset="4v3")
    obs = np.asarray(BatchedODG(c, 16).reset(seed=3), dtype=np.float32)
    for algo, seed in (("masked", 0), ("fa_maddpg", 5), ("maddpg", 6)):
        # the run's actors, straight from its policy.npz: per agent relu(o W0 + b0) ... tanh(h W2 + b2)
        with np.load(ROOT / f"results/runs/4v3/{algo}/seed{seed}/policy.npz") as z:
            w = [z[f"w{k}"].astype(np.float64) for k in range(3)]
            b = [z[f"b{k}"].astype(np.float64) for k in range(3)]
        h = obs.transpose(1, 0, 2).astype(np.float64)  # (N, B, obs_dim)
        for k in range(2):
            h = np.maximum(h @ w[k] + b[k], 0.0)
        expected = np.tanh(h @ w[2] + b[2]).transpose(1, 0, 2)
        for team, rows in (("defender", slice(0, 4)), ("attacker", slice(4, None))):
            shipped = load_mlp_policy(OPPONENTS_DIR / f"{algo}-4v3-seed{seed}-{team}.npz", c, team)
            np.testing.assert_allclose(shipped.act(obs[:, rows]), expected[:, rows], atol=1e-6)


def test_shipped_baselines_join_the_leagues_of_their_presets() -> None:
    from odg_env.eval.league import opponent_entries
    from odg_env.eval.opponents import OPPONENTS_DIR

    full = {e.name: e for e in opponent_entries()}
    assert {"fa_maddpg", "maddpg", "masked", "ippo", "ippo_bc", "ippo_residual"} <= set(full)
    assert all(
        len(e.defender) == len(e.attacker) >= 1 for n, e in full.items() if n not in ("ippo", "ippo_bc")
    )
    for algo in ("fa_maddpg", "maddpg", "masked"):  # seeds 0, 5 and 6, one run each, both teams
        assert len(full[algo].defender) == len(full[algo].attacker) == 3
    assert len(full["ippo_residual"].defender) == len(full["ippo_residual"].attacker) == 3  # seeds 0-2
    for defs in (None, LeagueDefinition(presets=("3v5",))):  # the baselines play one team, seeds 0-2
        entries = {e.name: e for e in opponent_entries(defs)}
        assert entries["ippo"].defender == () and len(entries["ippo"].attacker) == 3
        assert entries["ippo_bc"].attacker == () and len(entries["ippo_bc"].defender) == 3
    for preset in ("3v3", "3v4", "3v5", "4v3"):  # the shipped file plays its source's actions
        c = ODGConfig.from_kwargs(preset=preset)
        obs = np.asarray(BatchedODG(c, 8).reset(seed=5), dtype=np.float32)
        for algo, stem, team, rows in (
            ("ippo", "ippo_attacker", "attacker", slice(c.n_defenders, None)),
            ("ippo_bc", "ippo_bc_defender", "defender", slice(0, c.n_defenders)),
            ("ippo_residual", "ippo_residual_attacker", "attacker", slice(c.n_defenders, None)),
            ("ippo_residual", "ippo_residual_defender", "defender", slice(0, c.n_defenders)),
        ):
            src = load_mlp_policy(ROOT / f"baselines/reference/{stem}_{preset}_s2.npz", c, team)  # type: ignore[arg-type]
            got = resolve_policy(f"opponent:{algo}-seed2", c, team).act(obs[:, rows])  # type: ignore[arg-type]
            assert np.array_equal(got, src.act(obs[:, rows])), (preset, algo)
            if algo == "ippo_residual":  # the shipped file still names its scripted base
                assert (
                    load_mlp_policy(OPPONENTS_DIR / f"{algo}-{preset}-seed2-{team}.npz").residual
                    == "scripted"
                )


# ---------------------------------------------------------------------- submissions
def test_submission_names_are_unique() -> None:
    for taken in ("zero", "scripted", "fa_maddpg", "anchor:random"):
        with pytest.raises(SubmissionError, match="taken"):
            make_submission(taken, defender="zero", definition=TINY)
    with pytest.raises(SubmissionError, match="another submission"):
        make_submission("mine", defender="zero", definition=TINY, taken={"mine"})
    with pytest.raises(SubmissionError, match="neither"):
        make_submission("mine", definition=TINY)
    with pytest.raises(SubmissionError, match="two entries"):
        e = make_submission("mine", defender="zero", definition=TINY)
        population([e, e], opponents=False)


class WrongShape:
    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.zeros((obs.shape[0], 2))


def test_probe_explains_the_interface_in_one_error() -> None:
    with pytest.raises(SubmissionError) as info:
        make_submission("bad", attacker=WrongShape(), definition=TINY)
    msg = str(info.value)
    assert "expected finite actions of shape (2, 3, 2)" in msg and "(2, 3, 14)" in msg
    assert INTERFACE in msg and "(B, n_team, obs_dim)" in msg and "TeamView" in msg
    with pytest.raises(SubmissionError, match="no_such_module"):
        make_submission("bad", defender="no_such_module:policy", definition=TINY)


def test_submission_forms(tmp_path: Path, examples_path: None) -> None:
    run = ROOT / "results/runs/{preset}/fa_maddpg/seed0"
    weights = ROOT / "odg_env/eval/opponents/maddpg-3v3-seed0-attacker.npz"
    e = make_submission(
        "mixed",
        defender=[str(run), "league_submission_defender:policy"],
        attacker=str(weights),
        definition=TINY,
    )
    assert len(e.defender) == 2 and len(e.attacker) == 1
    with pytest.raises(SubmissionError, match="attackers"):
        make_submission("wrong-team", attacker="league_submission_defender:policy", definition=TINY)


# ---------------------------------------------------------------------- store and incremental runs
def test_a_new_submission_plays_only_the_matches_it_adds(tmp_path: Path, examples_path: None) -> None:
    store = ResultsStore(tmp_path / "league.sqlite")
    base = population(opponents=False)  # 3 anchors, both teams
    first = run_league(base, store, TINY, backend="serial")
    assert (first.played, first.skipped) == (9, 0)
    guard = make_submission("guard", defender="league_submission_defender:policy", definition=TINY)
    second = run_league([*base, guard], store, TINY, backend="serial")
    assert (second.played, second.skipped) == (3, 9)
    assert {(m[1], m[2]) for m in second.matches} == {("guard", a) for a in ("random", "zero", "scripted")}
    assert store.count() == 12
    assert run_league([*base, guard], store, TINY, backend="serial").played == 0
    cp = cross_play([*base, guard], store, TINY)
    assert cp.missing() == 0
    # the store records provenance with every row
    row = (
        sqlite3.connect(tmp_path / "league.sqlite")
        .execute("SELECT league, env_id, package_version, git_commit, hardware, timestamp FROM matches")
        .fetchone()
    )
    assert row[0] == "odg-league-v0" and row[1] == "odg" and all(row)


def test_a_store_of_the_per_run_layout_is_refused(tmp_path: Path) -> None:
    old = tmp_path / "old.sqlite"
    con = sqlite3.connect(old)
    con.execute("CREATE TABLE matches (id INTEGER PRIMARY KEY, defender_run INTEGER, attacker_run INTEGER)")
    con.commit()
    con.close()
    with pytest.raises(ValueError, match="earlier layout"):
        ResultsStore(old)


class FailsLater:
    """Passes the probe (batch of 2), fails in a match (a batch of 12)."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        if obs.shape[0] > 2:
            raise RuntimeError("boom")
        return np.zeros((obs.shape[0], obs.shape[1], 2), dtype=np.float32)


def test_a_failing_match_keeps_the_finished_ones(tmp_path: Path) -> None:
    store = ResultsStore(tmp_path / "s.sqlite")
    bad = make_submission("bad", attacker=FailsLater(), definition=TINY)
    entries = [*population(opponents=False), bad]
    with pytest.raises(RuntimeError, match="boom"):
        run_league(entries, store, TINY, backend="serial")
    assert store.count() == 3  # the anchors' attackers ran first against the random defenders
    assert ResultsStore(tmp_path / "s.sqlite").count() == 3  # committed, seen by a new connection


def test_process_backend_equals_serial_bit_for_bit(tmp_path: Path) -> None:
    entries = population(opponents=False)
    got = {}
    for backend in ("serial", "process"):
        store = ResultsStore(tmp_path / f"{backend}.sqlite")
        run_league(entries, store, TINY, backend=backend, workers=2)
        got[backend] = cross_play(entries, store, TINY).results["3v3-freeze"]
    assert got["serial"].keys() == got["process"].keys() and len(got["serial"]) == 9
    assert all(got["serial"][k].equals(got["process"][k]) for k in got["serial"])


# ---------------------------------------------------------------------- outputs
@pytest.fixture(scope="module")
def small_league(tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, dict[str, Any]]:
    tmp = tmp_path_factory.mktemp("league")
    sys.path.insert(0, str(EXAMPLES))
    try:
        d = LeagueDefinition(presets=("3v3",), crash_modes=("freeze", "continue"), episodes=10, num_worlds=10)
        subs = [
            make_submission("guard", defender="league_submission_defender:policy", definition=d),
            make_submission("dodger", attacker=["league_submission_attacker:policy", "random"], definition=d),
        ]
        entries = population(subs, opponents=False)
        store = ResultsStore(tmp / "l.sqlite")
        run_league(entries, store, d, backend="serial")
        cp = cross_play(entries, store, d)
        return cp, summarize_league(cp, rating_reps=50)
    finally:
        sys.path.remove(str(EXAMPLES))


def test_summary_ranks_both_teams_with_intervals(small_league: tuple[Any, dict[str, Any]]) -> None:
    cp, rec = small_league
    assert rec["missing_matches"] == 0
    defenders = {r["name"]: r for r in rec["teams"]["defender"]}
    attackers = {r["name"]: r for r in rec["teams"]["attacker"]}
    assert set(defenders) == {"random", "zero", "scripted", "guard"}
    assert set(attackers) == {"random", "zero", "scripted", "dodger"}
    # zero attackers never reach the target: every defender's episodes against them are not attacker wins
    zero_col = rec["matrix"]["attackers"].index("zero")
    assert all(row[zero_col] >= 0.5 for row in rec["matrix"]["payoff"])
    for r in [*defenders.values(), *attackers.values()]:
        lo, hi = r["win_rate_ci"]
        assert lo <= r["win_rate"] <= hi and hi > lo  # Wilson: no zero-width interval at 0 or 1
        assert r["rating_ci"][0] <= r["rating"] <= r["rating_ci"][1]
        assert set(r["scenarios"]) == {"3v3-freeze", "3v3-continue"}
    assert attackers["dodger"]["runs"] == 2 and attackers["dodger"]["iqm"] is not None
    # its two runs share the matches' episodes: as many episodes as a one-run entry
    assert attackers["dodger"]["episodes"] == attackers["zero"]["episodes"] == 4 * 2 * 10
    ranks = [r["rank"] for r in rec["teams"]["attacker"]]
    assert ranks == sorted(ranks) and ranks[0] == 1
    marl = to_marl_eval(cp)
    cell = marl["odg"]["3v3-continue"]["dodger/attacker"]["run_1"]["absolute_metrics"]
    assert len(cell["win_rate"]) == 4  # one value per defender run
    json.dumps(rec)
    md = to_markdown(rec)
    assert "| rank | entry |" in md and "3v3-continue" in md


def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.skipif(_chromium() is None, reason="needs Debian's chromium (.ci/run installs it)")
def test_html_page_renders_in_headless_chromium(
    small_league: tuple[Any, dict[str, Any]], tmp_path: Path
) -> None:
    _, rec = small_league
    page = tmp_path / "league.html"
    page.write_text(to_html(rec), encoding="utf-8")
    profile = tmp_path / "profile"
    cmd = [
        str(_chromium()),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={profile}",
        "--dump-dom",
        page.as_uri(),
    ]
    dom = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=True).stdout
    from html.parser import HTMLParser

    class Collect(HTMLParser):
        def __init__(self) -> None:
            super().__init__()
            self.rows: list[dict[str, str | None]] = []
            self.cells: list[dict[str, str | None]] = []
            self.ratings: list[dict[str, str | None]] = []

        def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
            a = dict(attrs)
            if tag == "tr" and a.get("class") == "rank-row":
                self.rows.append(a)
            if tag == "g" and a.get("class") == "cell":
                self.cells.append(a)
            if tag == "g" and a.get("class") == "rating":
                self.ratings.append(a)

    c = Collect()
    c.feed(dom)
    assert len(c.rows) == 8  # 4 defenders + 4 attackers
    assert {r["data-entry"] for r in c.rows} == {"random", "zero", "scripted", "guard", "dodger"}
    assert len(c.cells) == 16  # the 4 x 4 cross-play heatmap
    payoff = rec["matrix"]["payoff"]
    d_i = rec["matrix"]["defenders"].index("scripted")
    a_i = rec["matrix"]["attackers"].index("zero")
    cell = next(x for x in c.cells if x["data-defender"] == "scripted" and x["data-attacker"] == "zero")
    assert cell["data-payoff"] == f"{payoff[d_i][a_i]:.2f}"
    assert len(c.ratings) == 8


# ---------------------------------------------------------------------- CLI
def test_cli_runs_the_league_on_the_examples_and_exports(tmp_path: Path) -> None:
    from odg_env.cli import main

    store = tmp_path / "l.sqlite"
    out = tmp_path / "out"
    args = ["--store", str(store), "--episodes", "6", "--scenarios", "3v3-freeze", "--no-opponents"]
    assert (
        main(
            [
                "league",
                "submit",
                "guard",
                "--path",
                str(EXAMPLES),
                "--defender",
                "league_submission_defender:policy",
                *args,
            ]
        )
        == 0
    )
    run = ["league", "run", "--path", str(EXAMPLES), "--attacker", "dodger=league_submission_attacker:policy"]
    assert main([*run, "--backend", "serial", "--out", str(out), *args]) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "league.html",
        "league.json",
        "league.md",
        "marl_eval.json",
    ]
    rec = json.loads((out / "league.json").read_text())
    assert {r["name"] for r in rec["teams"]["defender"]} == {"random", "zero", "scripted", "guard"}
    assert rec["missing_matches"] == 0
    # a second run with the store's submissions plays nothing new
    assert main(["league", "run", "--backend", "serial", *args]) == 0
    assert ResultsStore(store).count() == 16


def test_cli_help_shows_defaults_and_scores(capsys: pytest.CaptureFixture[str]) -> None:
    from odg_env.cli import main

    with pytest.raises(SystemExit):
        main(["league", "run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: process)" in text and "(default: league.sqlite)" in text
    assert "Wilson" in text and "Nash" in text and "Bradley-Terry" in text
    from odg_env.eval.report import SCORES

    for score in SCORES:  # every score of the report is defined in the help
        assert f"{score.replace('_', ' ')} = " in text, score


def test_cli_refuses_an_anchor_name(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    from odg_env.cli import main

    with pytest.raises(SystemExit) as info:
        main(["league", "submit", "scripted", "--defender", "zero", "--store", str(tmp_path / "s.sqlite")])
    assert info.value.code == 2
    assert "taken by an anchor" in capsys.readouterr().err


def test_resolver_errors_name_the_bad_spec(tmp_path: Path) -> None:
    c = ODGConfig.from_kwargs(preset="3v5")
    with pytest.raises(ValueError, match=r"shipped: .*fa_maddpg"):
        resolve_policy("opponent:nope", c, "defender")
    with pytest.raises(ValueError, match=r"\{preset\} and \{crash_mode\}"):
        resolve_policy("runs/{algo}/seed0", c, "defender")
    with pytest.raises(ValueError, match="not an fa_maddpg run folder"):
        resolve_policy(str(tmp_path), c, "defender")
    with pytest.raises(ValueError, match="trained for 3 attackers"):
        resolve_policy(str(ROOT / "results/runs/3v3/maddpg/seed0"), c, "attacker")
    p = resolve_policy("opponent:maddpg-seed0", c, "attacker")
    assert p.act(np.zeros((4, 5, c.obs_dim), np.float32)).shape == (4, 5, 2)


def test_job_runner_refuses_bad_settings() -> None:
    from odg_env.eval.jobs import run_jobs

    with pytest.raises(ValueError, match="backend"):
        list(run_jobs(abs, [1], backend="threads"))
    with pytest.raises(ValueError, match="workers"):
        list(run_jobs(abs, [1], workers=0))
    assert sorted(run_jobs(abs, [-1, -2, 3], backend="serial")) == [(0, 1), (1, 2), (2, 3)]


def test_paired_differences_use_the_same_worlds(small_league: tuple[Any, dict[str, Any]]) -> None:
    _, rec = small_league
    pairs = rec["paired"]["defender"]
    names = [r["name"] for r in rec["teams"]["defender"]]
    assert [(p["a"], p["b"]) for p in pairs] == list(itertools.pairwise(names))
    for p in pairs:
        # 4 attacker entries (random, zero, scripted, dodger of two runs) x 2 scenarios x 10 episodes
        assert p["episodes"] == 4 * 2 * 10
        lo, hi = p["ci"]
        assert lo <= p["mean"] <= hi
        a = next(r for r in rec["teams"]["defender"] if r["name"] == p["a"])
        b = next(r for r in rec["teams"]["defender"] if r["name"] == p["b"])
        assert p["mean"] == pytest.approx(a["win_rate"] - b["win_rate"])


def test_module_attr_hash_follows_the_behaviour_not_only_the_module_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A module that loads a weights file: new weights are a new hash, the same behaviour keeps it."""
    from odg_env.eval.league import policy_hash
    from odg_env.eval.opponents import OPPONENTS_DIR

    (tmp_path / "reads_weights.py").write_text(
        "from pathlib import Path\n"
        "from odg_env.eval.weights import load_mlp_policy\n\n\n"
        "def policy(config, team):\n"
        "    return load_mlp_policy(Path(__file__).with_name('w.npz'), config, team)\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    s = Scenario("3v3", "freeze")
    weights = tmp_path / "w.npz"

    def hash_with(src: str) -> str:
        shutil.copyfile(OPPONENTS_DIR / src, weights)
        return policy_hash("reads_weights:policy", s, "attacker")

    first = hash_with("maddpg-3v3-seed0-attacker.npz")
    assert hash_with("masked-3v3-seed0-attacker.npz") != first  # other weights, same module file
    assert hash_with("maddpg-3v3-seed0-attacker.npz") == first
    # the same weights in a file of other bytes (metadata, compression): the same behaviour, the same hash
    p = load_mlp_policy(OPPONENTS_DIR / "maddpg-3v3-seed0-attacker.npz")
    p.meta["note"] = "re-saved"
    p.save(tmp_path / "resaved.npz")
    assert (tmp_path / "resaved.npz").read_bytes() != (
        OPPONENTS_DIR / "maddpg-3v3-seed0-attacker.npz"
    ).read_bytes()
    shutil.copyfile(tmp_path / "resaved.npz", weights)
    assert policy_hash("reads_weights:policy", s, "attacker") == first
