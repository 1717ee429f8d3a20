"""The paper's Figure 6 claims, checked on real SUMO runs with the shipped DDPG policy.

The assertions are properties of the APF and the path tracker in the four situations (signs,
what grows with what), not of the shipped DDPG weights: retraining the policy must not break
them. The four situations run once per module; the command's file writing is tested on them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from drl_safety.experiments.figure6 import main, run_figure6, snapshot_table, write_outputs


@pytest.fixture(scope="module")
def situations():
    return {s.key: s for s in run_figure6(seed=0)}


@pytest.mark.sumo
def test_apf_is_exactly_zero_with_nobody_around(situations) -> None:
    tr = situations["a"].trace
    assert (tr["nearest_opponent_m"] == 200.0).all()
    assert (tr["apf_steer"] == 0.0).all() and (tr["apf_accel"] == 0.0).all()
    # so the blend is the learning and tracking parts alone (weights 0.4 and 0.3)
    expected = np.clip(0.4 * tr["learning_steer"] + 0.3 * tr["tracking_steer"], -1, 1)
    np.testing.assert_allclose(tr["blend_steer"], expected, atol=1e-6)


@pytest.mark.sumo
def test_apf_acts_with_an_opponent_and_more_when_closer(situations) -> None:
    table = snapshot_table(list(situations.values())).set_index("situation")
    b, c = table.loc["b"], table.loc["c"]
    assert b["apf_accel"] < 0.0  # opponent ahead: brake
    assert c["apf_steer"] < 0.0 and c["apf_accel"] > 0.0  # rear left: steer right, speed up
    assert c["nearest_opponent_m"] < b["nearest_opponent_m"]
    assert abs(c["apf_steer"]) + abs(c["apf_accel"]) > abs(b["apf_steer"]) + abs(b["apf_accel"])


@pytest.mark.sumo
def test_path_tracking_steers_back_harder_far_from_the_centre(situations) -> None:
    # The start states (first step, 0.2 s in): d starts 1.1 m off its lane centre, c on it.
    # (Later c's APF pushes the car right: 0.34 m off at its 0.5 s snapshot with round 7's
    # policy in the blend, 1.1 m by 0.9 s, so the snapshots no longer separate the two.)
    c, d = (situations[k].trace.iloc[0] for k in "cd")
    assert abs(d["lane_offset_m"]) > 1.0 > 10 * abs(c["lane_offset_m"])
    assert np.sign(d["tracking_steer"]) == -np.sign(d["lane_offset_m"])  # back to the centre
    assert abs(d["tracking_steer"]) > abs(d["apf_steer"])
    assert abs(d["tracking_steer"]) > abs(c["tracking_steer"]) + 0.2


@pytest.mark.sumo
def test_command_writes_plots_and_table(situations, tmp_path: Path) -> None:
    written = write_outputs(list(situations.values()), tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in written)
    for name in ("fig6_commands.png", "fig6_snapshots.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len((tmp_path / "fig6_commands.csv").read_text().splitlines()) == 5
    assert "| situation" in (tmp_path / "fig6_commands.md").read_text()


def test_command_line_reports_a_bad_policy(tmp_path: Path, capsys) -> None:
    assert main(["--out", str(tmp_path), "--policy", str(tmp_path / "missing")]) == 2
    assert str(tmp_path / "missing") in capsys.readouterr().err
