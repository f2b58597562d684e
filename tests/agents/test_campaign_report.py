"""Campaign tables from episodes.csv rows: errors counted and listed, collisions by fault
and kind, monitor violations, and the one-line causes."""

from __future__ import annotations

from agents import campaign_report


def _row(**values):
    base = {"scenario": "family:x", "agent": "smpc", "seed": "1", "status": "ok", "error": "", "collision": "0.0",
            "collision_at_fault": "0.0", "collision_kind": "", "collision_time": "nan", "monitor_violations": "0.0",
            "first_violation_time": "nan", "first_violation": "", "mean_speed": "25.0", "min_distance": "3.0",
            "offroad": "0.0", "start_redraws": "1.0", "placement_redraws": "0.0", "lanes": "2",
            "ego_model": "bicycle"}  # fmt: skip
    return {**base, **values}


ROWS = [
    _row(seed="1", collision="1.0", collision_at_fault="1.0", collision_kind="rear_end", collision_time="6.0",
         monitor_violations="5.0", first_violation_time="4.2", min_distance="0.0",
         first_violation="t=4.2s tv=0 front unseen lane=same gap=120.0m v_tv=0.0m/s v_ev=30.0m/s hit_in=4.0s "
                         "applied=failsafe"),
    _row(seed="2", collision="1.0", collision_kind="from_behind", collision_time="3.0"),
    _row(seed="3", collision="1.0", collision_at_fault="1.0", collision_kind="side", collision_time="2.0"),
    _row(seed="4", status="error", error="RuntimeError: boom", collision="nan"),
]  # fmt: skip


def test_the_tally_counts_fault_kinds_violations_and_errors() -> None:
    t = campaign_report.tally(ROWS)
    assert (t["episodes"], t["errors"], t["collisions"], t["at_fault"], t["not_at_fault"]) == (4, 1, 3, 2, 1)
    assert t["kinds"] == {"rear_end": 1, "cut_in": 0, "side": 1, "from_behind": 1}
    assert campaign_report.kinds_cell(t["at_fault_kinds"]) == "2 (1 rear-end, 1 side)"
    assert (t["violation_episodes"], t["violation_steps"], t["min_distance"], t["start_redraws"]) == (1, 5.0, 0.0, 3.0)
    assert campaign_report.errors(ROWS) == ["family:x / smpc seed 4: RuntimeError: boom"]
    assert t["certificate_lost_episodes"] != t["certificate_lost_episodes"]  # NaN: no column (a run before it)
    lost = [_row(seed="5", certificate_lost_steps="2.0"), _row(seed="6", certificate_lost_steps="0.0")]
    assert campaign_report.tally(lost)["certificate_lost_episodes"] == 1


def test_flagged_before_contact_and_the_causes() -> None:
    assert campaign_report.flagged_before_contact(ROWS) == (1, 2)  # seed 3 had no violation before its side contact
    assert campaign_report.cause(ROWS[0]) == "a stopped car beyond the detection range (120 m ahead); applied: failsafe"
    lines = campaign_report.cause_lines(ROWS, "smpc")
    assert len(lines) == 2 and lines[0].startswith("family:x seed 1 (bicycle, 2 lanes): at-fault rear_end collision")
    counts = campaign_report.cause_counts(ROWS, "smpc")
    assert counts == {"a stopped car beyond the detection range; applied: failsafe": 1}
