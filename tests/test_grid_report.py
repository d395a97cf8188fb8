"""benchmarks/grid_report.py: the learning-curve figures of table1.md from a metrics.csv."""
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))

from grid_report import curve, last_band, steps_to  # noqa: E402


def test_curve_steps_to_and_last_band(tmp_path):
    rows = ["env_steps,success,eval_success,eval_success_r02",
            "50000,0.1,,", "100000,0.2,40.0,60.0", "150000,0.2,,", "200000,0.3,81.0,90.0",
            "300000,0.3,79.0,88.0", "400000,0.3,86.0,91.0", "500000,0.3,84.0,90.0"]
    (tmp_path / "metrics.csv").write_text("\n".join(rows) + "\n")
    pts = curve(tmp_path)
    assert pts == [(100000, 40.0), (200000, 81.0), (300000, 79.0), (400000, 86.0),
                   (500000, 84.0)]
    assert steps_to(pts, 80) == 200000 and steps_to(pts, 85) == 400000
    assert steps_to(pts, 90) is None
    assert last_band(pts) == 1.0  # last 20 %: 400K and 500K -> (86 - 84) / 2
    assert curve(tmp_path / "missing") == [] and last_band([]) is None
