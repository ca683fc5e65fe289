"""`runs trend`'s plot scaled to its data: one day reads in hours, a far limit does not squash the values."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timedelta

from PIL import Image

from arssp_hil.results.trend_plot import limit_steps, plot_trend, time_view, value_view


@dataclass
class Row:
    started: datetime
    value: float | None
    low: float | None = None
    high: float | None = 20.0
    variant: str | None = "v"
    unit: str = "arcsec"
    passed: bool = True


def test_one_day_spans_hours_not_years():
    day = datetime(2026, 12, 22, 9, 0)
    lo, hi = time_view([day, day + timedelta(hours=6)])
    assert timedelta(hours=6) < hi - lo < timedelta(hours=7)
    lo, hi = time_view([day])
    assert hi - lo == timedelta(minutes=10)


def test_a_far_limit_is_not_in_view_a_near_one_is():
    values = [0.38, 0.41, 0.40]
    lo, hi = value_view(values, [20.0])
    assert hi < 0.5 and lo > 0.3  # the 20″ limit off scale: the data fills the view
    lo, hi = value_view(values, [0.45])
    assert 0.45 < hi < 0.5


def test_trend_plot_writes_with_a_far_limit(tmp_path):
    day = datetime(2026, 12, 22, 9, 0)
    rows = [Row(day + timedelta(hours=h), 0.4 + 0.01 * h, passed=True) for h in range(4)]
    path = plot_trend(rows, "pitch_pointing_rms_arcsec", tmp_path / "t.png")
    with Image.open(path) as image:
        assert image.size == (800, 450)


def test_a_limit_spans_the_time_axis_even_for_runs_started_at_once():
    day = datetime(2026, 12, 22, 9, 0)
    view = time_view([day])
    xs, ys = limit_steps([(day, 30.0), (day, 30.0)], view)
    assert (xs[0], xs[-1]) == view and set(ys) == {30.0}
    xs, ys = limit_steps([(day, 30.0), (day + timedelta(hours=1), 35.0)], time_view([day, day + timedelta(hours=1)]))
    assert ys == [30.0, 30.0, 35.0, 35.0] and xs[1:3] == [day, day + timedelta(hours=1)]
