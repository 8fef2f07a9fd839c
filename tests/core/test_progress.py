"""Progress off a terminal: plain lines in a log, none for a short task, none when hidden."""

from stella_bench import _progress
from stella_bench._progress import progress_bar


def test_off_a_terminal_each_redraw_is_one_plain_line(capsys, monkeypatch):
    monkeypatch.setattr(_progress, "LOG_INTERVAL_S", 0.0)  # a line at every update
    for _ in progress_bar(range(3), progress=True, desc="work", unit="seq", miniters=1):
        pass
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert "\r" not in err and len(lines) >= 2 and all(line.startswith("work:") for line in lines)
    assert "3/3" in lines[-1] and err.endswith("\n")
    assert sum("3/3" in line for line in lines) == 1  # the final state once (tqdm draws it again on close)


def test_a_task_shorter_than_the_interval_prints_nothing_and_hidden_prints_nothing(capsys):
    with progress_bar(total=3, progress=True, desc="work") as bar:  # 30 s before the first line
        for stage in ("a", "b", "c"):
            bar.set_postfix_str(stage)  # a forced redraw waits too
            bar.update()
    for _ in progress_bar(range(3), progress=False, desc="work"):
        pass
    assert capsys.readouterr().err == ""


def test_a_long_step_without_updates_still_prints_a_line_every_interval(capsys, monkeypatch):
    import threading
    import time

    monkeypatch.setattr(_progress, "LOG_INTERVAL_S", 0.2)
    with progress_bar(total=2, progress=True, desc="slow", unit="cell") as bar:
        time.sleep(0.9)  # one step that takes four intervals: no update, so tqdm itself draws nothing
        bar.update(2)
    lines = capsys.readouterr().err.splitlines()
    waiting = [line for line in lines if "0/2" in line]
    assert len(waiting) >= 2, lines  # the heartbeat's lines, the same count with a later time
    assert any("2/2" in line for line in lines)
    assert not [t for t in threading.enumerate() if t.name == "progress-heartbeat"]  # stopped on close


def test_a_bar_never_closed_is_collected_and_its_heartbeat_stops(monkeypatch):
    import gc
    import threading
    import time

    from tqdm import tqdm

    monkeypatch.setattr(_progress, "LOG_INTERVAL_S", 0.05)
    bar = progress_bar(total=5, progress=True, desc="forgotten")
    bar.update()
    del bar  # its caller forgot to close it: it must not stay among tqdm's open bars
    gc.collect()
    time.sleep(0.2)
    assert not [b for b in tqdm._instances if getattr(b, "desc", "") == "forgotten"]
    assert not [t for t in threading.enumerate() if t.name == "progress-heartbeat"]
