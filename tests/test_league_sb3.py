"""An SB3 zip submission end to end: refused without trust, played in a league with it (API and CLI)."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from odg_env.eval.benchmark import LeagueDefinition, play_match
from odg_env.eval.league import SubmissionError, cross_play, make_submission, population, run_league
from odg_env.eval.policy import UntrustedFileError, resolve_policy
from odg_env.eval.store import ResultsStore

TINY = LeagueDefinition(presets=("3v3",), crash_modes=("freeze",), episodes=8, num_worlds=8)


@pytest.fixture(scope="module")
def sb3_zip(tmp_path_factory: pytest.TempPathFactory) -> str:
    """A tiny SB3 PPO attacker team for 3v3, saved as ``sb3-3v3.zip``; the spec names it per preset."""
    from odg_baselines.sb3_ippo import PPOSettings, train_team

    folder = tmp_path_factory.mktemp("sb3")
    ppo = PPOSettings(num_copies=1, n_steps=32, batch_size=32, n_epochs=1, hidden=(16,))
    train_team("attacker", timesteps=96, seed=0, opponent="random", ppo=ppo, preset="3v3").save(
        folder / "sb3-3v3"
    )
    return str(folder / "sb3-{preset}.zip")


def test_an_sb3_zip_is_refused_without_trust_and_played_with_it(sb3_zip: str, tmp_path: Path) -> None:
    with pytest.raises(SubmissionError, match="trust") as err:
        make_submission("sb3", attacker=sb3_zip, definition=TINY)
    assert "--trust-pickle" in str(err.value)
    entry = make_submission("sb3", attacker=sb3_zip, definition=TINY, trust_pickle=True)
    entries = population([entry], opponents=False)
    store = ResultsStore(tmp_path / "api.sqlite")
    # the league's run needs the trust too: its workers load the zip again
    with pytest.raises(UntrustedFileError):
        run_league(entries, store, TINY, backend="serial")
    run = run_league(entries, store, TINY, backend="serial", trust_pickle=True)
    assert (
        run.played == 3 * 4 - 3
    )  # the 3 anchors' defenders x 4 attackers, less the 3 stored before the refusal
    cp = cross_play(entries, store, TINY)
    assert cp.missing() == 0
    # the stored match is the zip's policy playing: replay it directly
    s = TINY.scenarios[0]
    c = s.config()
    policy = resolve_policy(sb3_zip, c, "attacker", trust_pickle=True)
    direct = play_match(resolve_policy("scripted", c, "defender"), policy, TINY, s)
    assert cp.results[s.name][("scripted", "sb3")].equals(direct)
    assert not direct.equals(cp.results[s.name][("scripted", "zero")])  # not a do-nothing team


@pytest.mark.slow
def test_the_cli_submits_and_plays_an_sb3_zip_only_with_trust_pickle(
    sb3_zip: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from odg_env.cli import main

    args = ["--store", str(tmp_path / "cli.sqlite"), "--episodes", "8", "--scenarios", "3v3-freeze"]
    args += ["--no-opponents"]
    with pytest.raises(SystemExit):
        main(["league", "submit", "sb3", "--attacker", sb3_zip, *args])
    assert "--trust-pickle" in capsys.readouterr().err
    assert main(["league", "submit", "sb3", "--attacker", sb3_zip, "--trust-pickle", *args]) == 0
    out = tmp_path / "out"
    run = ["league", "run", "--backend", "serial", "--out", str(out), *args]
    assert main([*run, "--trust-pickle"]) == 0
    text = (out / "league.md").read_text()
    assert "sb3" in text
    assert ResultsStore(tmp_path / "cli.sqlite").count() == 3 * 4
