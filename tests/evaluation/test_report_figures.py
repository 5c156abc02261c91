"""The report's episode figures: a GIF of a `dvae` success and of a failure, their timelines, the 3-D
interception with the arm drawn, and success against difficulty, all embedded in report.md."""

from __future__ import annotations

import functools

from PIL import Image

from dvi.evaluation import report


def test_report_embeds_episode_figures(tmp_path, monkeypatch, make_tiny_evaluation):
    ev, _ = make_tiny_evaluation(tmp_path, old=False)
    monkeypatch.setattr(report, "episode_gif", functools.partial(report.episode_gif, frames=3, size=(96, 72)))
    text = report.build_report(ev, tmp_path / "rep", report.ReportConfig(gif=True)).read_text()
    for name in (
        "difficulty.png",
        "interception.png",
        "timeline.png",
        "timeline-failure.png",
        "episode.gif",
        "episode-failure.gif",
    ):
        assert f"({name})" in text and (tmp_path / "rep" / name).stat().st_size > 1000, name
    assert "## Success against task difficulty" in text
    assert "`dvae`, task 1 (flying): failed: missed the ball" in text
    with Image.open(tmp_path / "rep" / "episode-failure.gif") as im:
        assert im.n_frames == 3 and im.size == (96, 72)
