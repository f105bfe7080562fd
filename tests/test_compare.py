"""``odg_baselines.compare``: the BASELINES.md table, as JSON and as Markdown."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from odg_baselines.compare import compare, main, markdown_table
from odg_env import ODGConfig
from odg_env.eval.runner import evaluate
from odg_env.eval.stats import wilson_interval

ROOT = Path(__file__).resolve().parents[1]
ATT = [str(ROOT / f"baselines/reference/ippo_attacker_3v3_s{k}.npz") for k in (0, 1)]
DEF = str(ROOT / "baselines/reference/ippo_bc_defender_3v3_s0.npz")


def test_markdown_rows_are_the_evaluated_outcomes_with_wilson_intervals(tmp_path: Path) -> None:
    table = compare("3v3", ATT, [DEF], episodes=40, seed=77)
    lines = markdown_table(table).splitlines()
    # header, rule, scripted-vs-scripted, two attacker seeds, their mean over seeds, one defender seed
    # (no over-seeds row for one seed)
    assert len(lines) == 7, lines
    env = ODGConfig.from_kwargs(preset="3v3")
    for line, (dspec, aspec, name) in zip(
        lines[2:],
        [("scripted", "scripted", "scripted"), ("scripted", ATT[0], "ippo_attacker_3v3_s0"),
         ("scripted", ATT[1], "ippo_attacker_3v3_s1")],
        strict=False,
    ):  # fmt: skip
        res = evaluate(dspec, aspec, env, episodes=40, seed=77)
        wins = int(res.outcomes["attackers_win"])
        lo, hi = wilson_interval(wins, 40)
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[0] == name
        assert cells[2] == f"{100 * wins / 40:.1f}% [{100 * lo:.1f}, {100 * hi:.1f}]"
        mean_length = sum(res.per_episode["length"]) / 40
        assert cells[4].startswith(f"{mean_length:.1f} ["), (cells, mean_length)
    over = [c.strip() for c in lines[5].strip("|").split("|")]
    assert over[:2] == ["2 seeds", "scripted"] and "(over seeds)" in over[2] and over[3:] == ["", ""]
    assert [c.strip() for c in lines[6].strip("|").split("|")][:2] == ["scripted", "ippo_bc_defender_3v3_s0"]
    # the CLI renders a saved table the same way, and refuses a file that is not one
    saved = tmp_path / "t.json"
    saved.write_text(json.dumps(table))
    assert main(["--from", str(saved), "--markdown"]) == 0
    (tmp_path / "bad.json").write_text("[1, 2]")
    with pytest.raises(SystemExit) as err:
        main(["--from", str(tmp_path / "bad.json"), "--markdown"])
    assert err.value.code == 2


def test_paired_differences_compare_each_team_with_the_scripted_team_on_the_same_episodes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from odg_baselines.compare import paired_vs_scripted
    from odg_env.eval.benchmark import LeagueDefinition, Scenario, play_match
    from odg_env.eval.policy import resolve_policy
    from odg_env.sim.state import ATTACKERS_WIN

    same, worse = paired_vs_scripted("3v3", "attacker", ["scripted", "zero"], episodes=300, seed=5)
    assert same["difference"] == [0.0, same["difference"][1], same["difference"][2]]
    assert same["learned"] == same["scripted"] and same["mcnemar_p"] == 1.0
    assert same["difference"][1] < 0.0 < same["difference"][2]  # Agresti-Min: a width even when all agree
    # Attackers that do nothing never win: every scripted win is a discordant pair.
    assert worse["learned"] == 0.0 and worse["difference"][0] == -worse["scripted"] < -0.5
    assert worse["difference"][2] < 0.0 and worse["mcnemar_p"] < 1e-6
    definition = LeagueDefinition(name="odg-baselines-paired", presets=("3v3",), crash_modes=("freeze",),
                                  episodes=300, seed=5)  # fmt: skip
    env = Scenario("3v3", "freeze").config()
    pair = (resolve_policy("scripted", env, "defender"), resolve_policy("scripted", env, "attacker"))
    direct = play_match(*pair, definition, Scenario("3v3", "freeze"))
    assert same["scripted"] == float((direct.outcome == ATTACKERS_WIN).mean())
    with pytest.raises(ValueError, match="team must be"):
        paired_vs_scripted("3v3", "goalie", ["scripted"], episodes=10)
    assert main(["--preset", "3v3", "--attackers", ATT[0], "--episodes", "20", "--paired",
                 "--paired-episodes", "200", "--markdown", "--out", str(tmp_path / "t.json")]) == 0  # fmt: skip
    text = capsys.readouterr().out
    assert "Paired against the scripted team" in text and "| attackers | ippo_attacker_3v3_s0 |" in text
    saved = json.loads((tmp_path / "t.json").read_text())
    assert saved["paired_vs_scripted"]["attackers"][0]["episodes"] == 200
