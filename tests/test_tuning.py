"""The tuning state machine (paper Sec. V): Tx turns 20 deg at a time until an Rx hears it."""
import math

import pytest

from owc_hw.tuning import TuningConfig, TuningState, TxTuning


def drive(sm, rx_heading_deg=None, t_end=60.0, dt=0.05, fov_deg=100.0):
    """Simulate: turns finish after 0.2 s; an Rx 'hears' when the Tx faces rx_heading within
    a narrow beam of +-5 deg (the narrowest case the 20 deg steps must still find)."""
    t, turn_started, turns = 0.0, None, []
    sm.start(t, 0.0)
    while t < t_end and sm.state not in (TuningState.LOCKED, TuningState.FAILED):
        t += dt
        act = sm.update(t, turn_done=turn_started is not None and t - turn_started >= 0.2)
        if act.turn_to is not None:
            turns.append(math.degrees(act.turn_to))
            turn_started = t
        if sm.state is TuningState.DWELL and rx_heading_deg is not None:
            err = (math.degrees(sm.heading_of(sm.step)) - rx_heading_deg + 180) % 360 - 180
            if abs(err) <= 10.0:
                sm.on_signal(t)
    return t, turns


def test_steps_of_20_degrees_until_the_rx_reports():
    sm = TxTuning(TuningConfig(step_deg=20.0, dwell_s=0.5))
    t, turns = drive(sm, rx_heading_deg=95.0)
    assert turns == pytest.approx([20.0, 40.0, 60.0, 80.0, 100.0][:len(turns)])
    assert sm.state is TuningState.LOCKED and sm.step == 5
    assert math.degrees(sm.locked_heading) == pytest.approx(100.0)
    assert sm.update(t + 10, True).turn_to is None            # locked: no more turns
    assert "locked" in sm.describe()


def test_signal_at_the_start_heading_needs_no_turn():
    sm = TxTuning()
    sm.start(0.0, 1.0)
    act = sm.on_signal(0.1)
    assert act.stop and sm.state is TuningState.LOCKED and sm.locked_heading == pytest.approx(1.0)


def test_full_turn_without_report_fails_after_18_headings():
    sm = TxTuning(TuningConfig(step_deg=20.0, dwell_s=0.3))
    _, turns = drive(sm, rx_heading_deg=None)
    assert sm.state is TuningState.FAILED
    assert len(turns) == 17                                   # 18 headings incl. the start
    wrapped = [(a + 360) % 360 for a in turns]
    assert wrapped == pytest.approx([20.0 * k for k in range(1, 18)])


def test_stuck_turn_times_out_and_abort_stops():
    sm = TxTuning(TuningConfig(dwell_s=0.1, turn_timeout_s=1.0))
    sm.start(0.0, 0.0)
    assert sm.update(0.2, False).turn_to is not None
    assert sm.state is TuningState.TURNING
    sm.update(0.5, False)
    assert sm.state is TuningState.TURNING                    # still turning
    sm.update(1.3, False)
    assert sm.state is TuningState.DWELL                      # the cube never answered
    assert sm.abort().stop and sm.state is TuningState.IDLE
    assert not sm.on_signal(2.0).stop                         # idle ignores reports


def test_bad_config_named():
    with pytest.raises(ValueError, match="step_deg"):
        TuningConfig(step_deg=0.0)
