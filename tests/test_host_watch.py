"""host_watch (the realtime kill test's witness of a stalled host) sees a stall when one
happens: here its thread is kept from running by holding the GIL for 0.5 s."""
import sys
import time

from host_watch import HostWatch, steal_s


def test_host_watch_records_a_stall_of_its_thread():
    with HostWatch(period_s=0.01, late_s=0.1) as host:
        time.sleep(0.05)
        host.mark()
        old = sys.getswitchinterval()
        sys.setswitchinterval(5.0)          # the busy loop below keeps the GIL for its 0.5 s
        try:
            t0 = time.monotonic()
            while time.monotonic() - t0 < 0.5:
                pass
        finally:
            sys.setswitchinterval(old)
        time.sleep(0.05)
        report = host.report()
    assert report["host stall s"] >= 0.3 and report["steal s"] >= 0.0, report
    assert host.longest_stall(t0, t0 + 0.5) >= 0.3, host.late
    assert host.longest_stall(t0 + 5.0, t0 + 6.0) == 0.0    # nothing recorded in another window


def test_steal_time_is_read_and_never_goes_back():
    a = steal_s()
    b = steal_s()
    assert 0.0 <= a <= b
