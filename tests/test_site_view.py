"""`earthcut show`: the picture of a mission before it runs — a PNG with the site, the ROI, every base location's
footprint, reach, tail swing and finishable part, and the dump area; a bad mission gets located errors, exit 2."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import pytest
from matplotlib.patches import Circle, Polygon

from earthcut.executive import cli
from earthcut.executive.mission import load_mission
from earthcut.executive.registry import Registry, using
from earthcut.executive.site_view import draw_site, finishable_parts

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = ROOT / "missions"
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(autouse=True)
def installed():
    with using(Registry()) as registry:  # the real planner decides what each base location can finish
        yield registry


@pytest.fixture(scope="module")
def slope45():
    with using(Registry()):
        return load_mission(MISSIONS / "slope45.yaml")


@pytest.mark.parametrize("name", ["slope45", "quick"])
def test_show_writes_a_png(tmp_path, capsys, name):
    out = tmp_path / "pictures" / "site.png"
    assert cli.main(["show", str(MISSIONS / f"{name}.yaml"), "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == PNG and out.stat().st_size > 30_000
    assert capsys.readouterr().out.strip().endswith(f"wrote {out}")


def _legend(ax) -> list[str]:
    return [text.get_text() for text in ax.get_legend().get_texts()]


def test_the_site_panel_has_every_part_of_the_mission(slope45):
    fig = draw_site(slope45)
    try:
        site, roi = fig.axes[:2]  # then their colour bars
        labels = _legend(site)
        for expected in ("ROI", "crawler footprint (4.94 x 3.2 m)", "tail swing (r 3.2 m)",
                         "reach at the target's height"):
            assert expected in labels
        assert any(label.startswith("dump area") for label in labels)
        assert [label for label in labels if label.startswith("base location ")] == [
            "base location 1 (-1, 2.4, 0 deg)", "base location 2 (-1, 3.5, 0 deg)", "base location 3 (-1, 4.6, 0 deg)"]
        shares = [label for label in labels if "can finish" in label]
        assert shares == ["base 1 can finish 96 % of the ROI", "base 2 can finish 99 % of the ROI",
                          "base 3 can finish 96 % of the ROI"]  # what `earthcut validate` reports
        circles = [p for p in site.patches if isinstance(p, Circle)]
        tail = slope45.machine.spec.upper.tail_swing_radius
        assert sum(abs(c.get_radius() - tail) < 1e-9 for c in circles) == 3
        assert len(circles) == 3 * 3  # per base location: tail swing, nearest and farthest reach
        footprints = [p for p in site.patches if isinstance(p, Polygon) and p.get_xy().shape == (5, 2)]
        assert len(footprints) >= 3
        assert site.get_xlim() == (-10.0, 14.0) and site.get_ylim() == (-6.0, 13.0)  # the site area
        assert "ROI" in _legend(roi) and "m^3 to cut" in roi.get_title()
    finally:
        plt.close(fig)


def test_what_each_base_location_can_finish_is_the_planners_answer(slope45):
    points, by_base, decided_by = finishable_parts(slope45)
    assert decided_by == "the planner" and by_base.shape == (3, len(points))
    assert by_base.any(axis=0).all()  # every part of the ROI by some base location
    without = type(slope45)(**{**vars(slope45), "finishable": None})  # a planner that cannot tell: reach
    points, by_base, decided_by = finishable_parts(without)
    assert decided_by == "reach" and by_base.shape == (3, len(points)) and by_base.any()


def test_a_bad_mission_gets_located_errors_and_exit_2(tmp_path, capsys):
    out = tmp_path / "site.png"
    bad = ROOT / "tests" / "data" / "missions" / "crawler_on_roi.yaml"
    assert cli.main(["show", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}:" in err and "base_locations[1]" in err and not out.exists()
