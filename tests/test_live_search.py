"""Silent drops as `mavid live` reports them (issue 12): the offline search runs on the online
cue, periodically (the cue is weak in a slow log), again after a detection on the data since,
and once more at the end; a report is made only when analyze would make it (backed by a
channel's significant shift)."""

from __future__ import annotations

from mavid.bench.detect_flights import FlightSpec, fly
from mavid.bench.live import replay_live, summarise, table
from mavid.drop import CHANGE_OF_DYNAMICS, PAYLOAD_DROP


def test_live_finds_a_silent_drop_in_a_10_hz_log(tmp_path):
    """bench detect's steps flight 1, logged at 10 Hz: the online cue (40 samples in its 4 s
    memory) never alarmed on it and live reported nothing; the periodic search finds it."""
    path = tmp_path / "f10.tlog"
    truth = fly(FlightSpec("steps", "calm", "drop", 55.42254535993637, 120.0, 1, 10.0), path)
    t_true = truth["event"]["time"]
    r = replay_live(path)
    first, final = r["first"], r["final"]
    assert first is not None and first["kind"] == PAYLOAD_DROP and first["at"] > t_true
    assert final["source"] == "detected" and final["kind"] == PAYLOAD_DROP
    lo, hi = final["interval"]
    assert lo <= t_true <= hi, (lo, t_true, hi)
    assert abs(final["t"] - t_true) < 0.5 and hi - lo < 5.0
    assert r["searches"] >= 3 and r["search_seconds"] > 0


def test_live_reads_a_pick_up_as_a_change_and_stays_silent_without_one(tmp_path):
    rows = []
    for event, t_event, seed in (("pickup", 60.0, 900), ("none", 0.0, 501)):
        path = tmp_path / f"{event}.tlog"
        truth = fly(FlightSpec("steps", "calm", event, t_event, 90.0, seed), path)
        rows.append({"inputs": "steps", "air": "calm", "event": event, "seed": seed,
                     "duration": 90.0, "t_true": truth["event"]["time"], **replay_live(path)})
    pickup, none = rows
    assert pickup["final"] is not None and pickup["final"]["kind"] == CHANGE_OF_DYNAMICS
    assert none["final"] is None and none["first"] is None
    s = summarise(rows)[0]
    assert (s["false"], s["no_drop"], s["pickup_as_drop"], s["pickups"]) == (0, 1, 0, 1)
    assert all(len(line) <= 80 for line in table([s]).splitlines())


def test_a_search_window_is_the_tail_of_the_channel(tmp_path):
    """Searches in flight see the last SEARCH_WINDOW s (a bounded cost on a long flight): the
    windowed channel is the full one's samples from `since` on."""
    import numpy as np

    from mavid.live.replay import replay

    path = tmp_path / "w.tlog"
    fly(FlightSpec("steps", "calm", "none", 0.0, 60.0, 502), path)
    s = replay(path)
    full, part = s.x.channel("roll"), s.x.channel("roll", since=30.0)
    assert part.t[0] >= 30.0 and part.t[-1] == full.t[-1]
    i = int(np.searchsorted(full.t, part.t[0]))
    assert np.allclose(full.t[i:], part.t) and np.allclose(full.y[i:], part.y)
    assert np.allclose(full.u[i:], part.u)
    chans = s.channel_data(since=30.0)
    assert all(c.t[0] >= 30.0 for c in chans.values() if hasattr(c, "t"))


def test_a_live_link_searches_in_the_background_and_finds_what_a_replay_finds(tmp_path):
    """`mavid live` (LiveSession(background=True)) runs its searches in a worker thread: a
    search takes seconds, and inside handle() it held back the link state and the messages
    behind it. Fed as a replay is but waiting for each search (as a realtime link would, the
    search being faster than the flight), the worker's searches report what a replay's
    inline ones report, at the same vehicle times, and the final reports agree."""
    import threading
    import time

    from mavid.live.replay import tlog_messages
    from mavid.live.search import Search
    from mavid.live.session import LiveSession

    path = tmp_path / "bg.tlog"
    fly(FlightSpec("steps", "calm", "drop", 55.42254535993637, 120.0, 1, 10.0), path)
    inline = LiveSession(detect=True)
    want = [(inline.x.t_boot, ev["t"], ev["drop"]["kind"])
            for msg in tlog_messages(path)
            for ev in inline.handle(msg, wall=msg._timestamp) if ev["event"] == "drop"]
    assert want

    threads: list[str] = []
    run = Search.run

    def spy(self):
        threads.append(threading.current_thread().name)
        return run(self)

    Search.run = spy
    try:
        bg = LiveSession(detect=True, background=True)
        got = []
        for msg in tlog_messages(path):
            evs = bg.handle(msg, wall=msg._timestamp)
            deadline = time.monotonic() + 60.0
            while bg.worker.busy and time.monotonic() < deadline:
                time.sleep(0.01)
                evs += bg.tick()
            got += [(bg.x.t_boot, ev["t"], ev["drop"]["kind"]) for ev in evs
                    if ev["event"] == "drop"]
        final = bg.final_report()
    finally:
        Search.run = run
    assert got == want
    assert len(threads) > 2 and all(n.startswith("mavid-search") for n in threads[:-1])
    assert threads[-1] == threading.current_thread().name  # the final search: inline
    assert final["drop"] == inline.final_report()["drop"]


def test_a_search_that_raises_in_the_worker_is_an_event_and_live_goes_on(tmp_path,
                                                                          monkeypatch):
    """A live link must not die of one failed search: the error is an event, counted in
    the final report, and later searches run."""
    import time

    from mavid.live import search
    from mavid.live.replay import tlog_messages
    from mavid.live.session import LiveSession

    path = tmp_path / "e.tlog"
    fly(FlightSpec("steps", "calm", "none", 0.0, 60.0, 503, 10.0), path)
    calls = []

    def broken(chans, **kw):
        calls.append(len(chans))
        raise ArithmeticError("a search that broke")

    monkeypatch.setattr(search, "detect_drop", broken)
    s = LiveSession(detect=True, background=True)
    errors = []
    for msg in tlog_messages(path):
        evs = s.handle(msg, wall=msg._timestamp)
        while s.worker.busy:
            time.sleep(0.01)
            evs += s.tick()
        errors += [e for e in evs if e["event"] == "search_error"]
    assert len(errors) >= 2 and len(calls) >= 2
    assert all("ArithmeticError: a search that broke" == e["error"] for e in errors)
    monkeypatch.undo()
    final = s.final_report()
    assert final["searches"]["errors"] == [e["error"] for e in errors]
    assert final["drop"] is None and final["searches"]["n"] == len(calls) + 1
