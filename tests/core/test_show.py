"""Pictures (`stella_bench.reports.pictures`, `stella-bench show`): the pseudo-frame's colours, tracks
drawn where they are, a movie with one frame per window, and bad input in one line."""

from __future__ import annotations

import numpy as np
import pytest
from builders import as_truth, linear_track

from stella_bench.cli import main
from stella_bench.data.events import EventStream
from stella_bench.data.sequence import write_sequence
from stella_bench.data.track_files import write_tracks
from stella_bench.reports.pictures import OFF_COLOUR, ON_COLOUR, draw_span, event_image, write_movie

W, H = 64, 48


def stream(x, y, t, p, width=W, height=H):
    return EventStream(
        np.asarray(x, np.uint16),
        np.asarray(y, np.uint16),
        np.asarray(t, np.int64),
        np.asarray(p, np.int8),
        width,
        height,
    )


def test_the_pseudo_frame_is_red_for_on_blue_for_off_and_black_elsewhere():
    events = stream([2, 2, 2, 0], [1, 1, 1, 0], [0, 1, 2, 3], [1, 1, 1, 0], width=4, height=3)
    image = event_image(events, 4, 3)
    assert image.shape == (3, 4, 3)
    assert np.allclose(image[1, 2], ON_COLOUR)  # the busiest pixel, all ON: full ON colour
    off = image[0, 0]
    assert off[2] > off[0] and np.allclose(off / OFF_COLOUR, off[2] / OFF_COLOUR[2])  # OFF, dimmer
    others = np.ones((3, 4), bool)
    others[1, 2] = others[0, 0] = False
    assert not image[others].any()


# A particle crossing at 1000 px/s along y = 20 px; the "prediction" runs 8 px below it.
TRUTH = as_truth(linear_track(0, 41, x0=10.0, y0=20.0, u=1000.0))
PREDICTED = linear_track(7, 41, x0=10.0, y0=28.0, u=1000.0)


def pixel_colour(figure, ax, x, y):
    """RGB (0..1) of the rendered figure at data position (x, y)."""
    figure.canvas.draw()
    buffer = np.asarray(figure.canvas.buffer_rgba())[..., :3] / 255.0
    col, row = ax.transData.transform((x, y))
    return buffer[buffer.shape[0] - round(float(row)), round(float(col))]


def test_ground_truth_is_drawn_white_and_tracks_green_where_they_are():
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    figure = draw_span(stream([], [], [], []), TRUTH, PREDICTED, t0_s=0.0, t1_s=0.05, title="t")
    FigureCanvasAgg(figure)
    (ax,) = figure.axes
    assert np.all(pixel_colour(figure, ax, 25.0, 20.0) > 0.9)  # white: the truth at t = 15 ms
    r, g, b = pixel_colour(figure, ax, 25.0, 28.0)
    assert g > 0.9 and r < 0.5 and b < 0.5  # green: the prediction
    assert np.all(pixel_colour(figure, ax, 25.0, 40.0) < 0.1)  # black: no events, no track


def test_a_movie_has_one_frame_per_window_and_shows_the_particle_where_it_is(tmp_path):
    import cv2

    path = tmp_path / "m.mp4"
    n = write_movie(path, stream([], [], [], []), TRUTH, None, t0_s=0.0, t1_s=0.02, frame_s=2e-3)
    capture = cv2.VideoCapture(str(path))
    frames = []
    ok, frame = capture.read()
    while ok:
        frames.append(frame)
        ok, frame = capture.read()
    assert n == 10 and len(frames) == 10
    scale = 10  # 640 px across for a 64 px sensor
    assert frames[0].shape == (H * scale, W * scale, 3)
    # At the end of window k the particle is at x = 10 + 1000 (k + 1) 2 ms; its dot is white there.
    for k in (0, 9):
        x = 10.0 + 1000.0 * (k + 1) * 2e-3
        row, col = round((20.0 + 0.5) * scale - 0.5), round((x + 0.5) * scale - 0.5)
        assert frames[k][row, col].min() > 180
        assert frames[k][row + 3 * scale, col].max() < 60  # and black three pixels below
    assert not list(tmp_path.glob(".*part*"))  # no temporary file left


@pytest.fixture
def sequence(tmp_path):
    t = np.arange(0, 40_000, 100)
    events = stream(np.rint(10 + 1000 * t * 1e-6), np.full(len(t), 20), t, np.ones(len(t)))
    path = tmp_path / "seq_000.h5"
    write_sequence(path, events, TRUTH, {"duration_s": 0.05, "gt_rate_hz": 1000.0})
    return path


def test_show_draws_a_tracks_file_and_refuses_bad_input_in_one_line(sequence, tmp_path, capsys):
    tracks = write_tracks(tmp_path / "pred.csv", PREDICTED)
    out = tmp_path / "p.png"
    assert main(["show", str(sequence), "--tracks", str(tracks), "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    capsys.readouterr()
    for argv, message in (
        (["--out", str(tmp_path / "p.gif")], "--out must end in .png or .mp4; got"),
        (["--out", str(out), "--t0", "40000", "--t1", "30000"], "--t0 and --t1 must satisfy 0 <= t0 < t1"),
        (["--out", str(out), "--results", str(tmp_path)], "--results and --method go together"),
    ):
        assert main(["show", str(sequence), *argv]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, err
