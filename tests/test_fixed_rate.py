"""The services' fixed-rate schedule on a fake clock: due times, late and missed ticks."""

from __future__ import annotations

import pytest

from rollerctl.fixed_rate import FixedRate


class FakeTime:
    """A clock that only sleeps move, each sleep 0.1 ms longer than asked."""

    def __init__(self) -> None:
        self.now_s = 100.0
        self.slept: list[float] = []

    def clock(self) -> float:
        """Now [s]."""
        return self.now_s

    def sleep(self, seconds: float) -> None:
        """Advance the clock past ``seconds``."""
        self.slept.append(seconds)
        self.now_s += seconds + 0.0001  # a sleep overshoots


def test_ticks_keep_their_due_times_whatever_the_sleeps_overshoot():
    t = FakeTime()
    rate = FixedRate(0.002, t.clock, t.sleep)
    starts = [rate.wait() for _ in range(1000)]
    assert starts[0] == pytest.approx(100.0)
    # 1000 ticks take 999 periods (plus the last overshoot): no drift from the overshoots
    assert starts[-1] - starts[0] == pytest.approx(999 * 0.002, abs=2e-4)
    assert rate.missed == 0 and rate.late == 0  # each starts 0.1 ms after its due time: a sleep


def test_a_stall_is_counted_once_and_not_caught_up_with_a_burst():
    t = FakeTime()
    rate = FixedRate(0.002, t.clock, t.sleep)
    rate.wait()
    t.now_s += 0.05  # the work of one tick took 50 ms
    stalled = rate.wait()
    assert rate.missed == 1
    t.slept.clear()
    after = rate.wait()
    assert after - stalled == pytest.approx(0.002, abs=2e-4)  # the next tick a period later
    assert len(t.slept) == 1


def test_a_tick_a_little_late_is_late_but_not_missed():
    t = FakeTime()
    rate = FixedRate(0.002, t.clock, t.sleep)
    rate.wait()
    t.now_s += 0.003  # 1 ms past the next due time: late, within a period
    rate.wait()
    assert (rate.late, rate.missed) == (1, 0)


def test_the_period_must_be_positive():
    with pytest.raises(ValueError, match="positive"):
        FixedRate(0.0)
