"""The pacing benchmark's machine-stall measure: only where every CPU's probe was late."""
from energy_aware_controller.tools.bench.fri_pacing import machine_stall, share_of_running_slots

PERIOD_NS = 1_000_000


def test_a_stall_on_one_cpu_only_is_not_the_machine():
    cpu0 = [(10_000_000, 14_000_000)]
    cpu1 = [(30_000_000, 31_000_000)]
    assert machine_stall([cpu0, cpu1], PERIOD_NS) == {
        "machine_stalls": 0, "machine_stalled_ms": 0.0, "machine_stalled_slots": 0}


def test_the_machine_stalled_where_every_cpu_was_late_at_once():
    cpu0 = [(10_000_000, 14_000_000), (50_000_000, 59_000_000), (80_000_000, 81_000_000)]
    cpu1 = [(11_500_000, 15_000_000), (52_000_000, 53_000_000), (54_000_000, 60_000_000)]
    # overlaps: 11.5-14 ms, 52-53 ms, 54-59 ms; 80-81 ms is cpu0's alone
    assert machine_stall([cpu0, cpu1], PERIOD_NS) == {
        "machine_stalls": 3, "machine_stalled_ms": 8.5, "machine_stalled_slots": 8}


def test_three_cpus_need_all_three():
    cpu0 = [(0, 10_000_000)]
    cpu1 = [(2_000_000, 8_000_000)]
    cpu2 = [(7_000_000, 20_000_000)]
    assert machine_stall([cpu0, cpu1, cpu2], PERIOD_NS)["machine_stalled_ms"] == 1.0
    assert machine_stall([cpu0, cpu1, []], PERIOD_NS)["machine_stalls"] == 0


def test_the_share_leaves_out_the_stalled_slots():
    assert share_of_running_slots(990, 1000, 10) == 100.0
    assert share_of_running_slots(980, 1000, 10) == round(100 * 980 / 990, 3)
    assert share_of_running_slots(0, 5, 9) != share_of_running_slots(0, 5, 9)  # nothing ran: NaN
