"""owc_common.stats: the one 95 % interval every report uses (evaluate, graph_report,
grid_report). Before, evaluate and graph_report used 1.96 standard errors whatever the count:
at the demo's 10 episodes that is 13 % narrower than the t interval."""
import math

import pytest

from owc_common.stats import mean_ci95, t95


def test_t95_is_the_student_quantile_and_tends_to_1_96():
    assert t95(1) == pytest.approx(12.706) and t95(2) == pytest.approx(4.303)
    assert t95(9) == pytest.approx(2.262)           # 10 episodes: the demo
    assert t95(30) == pytest.approx(2.042, abs=0.01) and t95(9999) == pytest.approx(1.96, abs=1e-3)
    assert all(t95(d) > t95(d + 1) > 1.96 for d in range(1, 60))
    with pytest.raises(ValueError, match="df=0"):
        t95(0)


def test_mean_ci95_of_few_and_of_no_values():
    mean, half = mean_ci95([0.0, 1.0])
    assert mean == 0.5 and half == pytest.approx(12.706 * math.sqrt(0.5) / math.sqrt(2))
    mean, half = mean_ci95([1.0] * 10)
    assert mean == 1.0 and half == 0.0
    mean, half = mean_ci95([0.7])
    assert mean == 0.7 and math.isnan(half)
    assert all(math.isnan(x) for x in mean_ci95([]))


def test_graph_report_arrival_uses_the_t_interval(tmp_path):
    import json

    from owc_bringup.graph_report import arrival
    vals = [0.0, 1.0, 1.0, 0.5, 1.0, 0.5, 1.0, 0.0, 1.0, 1.0]
    path = tmp_path / "summary.jsonl"
    path.write_text("".join(json.dumps({"arrival_10": v, "arrival_20": v}) + "\n" for v in vals))
    out = arrival(str(path))
    mean, half = mean_ci95(vals)
    assert out["episodes"] == 10 and out["arrival_20"] == pytest.approx(100 * mean)
    assert out["arrival_20_ci95"] == pytest.approx(100 * half)
    sd = math.sqrt(sum((v - mean) ** 2 for v in vals) / 9)
    assert out["arrival_20_ci95"] > 100 * 1.96 * sd / math.sqrt(10) * 1.1   # not 1.96
