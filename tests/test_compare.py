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
