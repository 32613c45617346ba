"""Live session: MAVLink messages -> per-channel (t, u, y) samples -> streaming estimators and
drop detection -> the drop report.

    session = LiveSession()          # or LiveSession(sysid=N)
    for msg in messages:             # pymavlink messages, any order, losses allowed
        for ev in session.handle(msg, wall=time.monotonic()):
            ...                      # {"event": "drop" | "reboot", ...}
    session.rows(); session.final_report()

Channels follow mavid.channels (names, units, stick normalisation with RCn_MIN/TRIM/MAX and
RCMAP_* from PARAM_VALUE when they arrived, else 1000/1500/2000 µs): roll/pitch [deg] and
yaw_rate [deg/s] from ATTITUDE, altitude [m] and climb_rate [m/s] from GLOBAL_POSITION_INT
(else LOCAL_POSITION_NED, else VFR_HUD), vx/vy [m/s] heading frame from LOCAL_POSITION_NED (else
GLOBAL_POSITION_INT) and ATTITUDE.yaw; sticks from RC_CHANNELS or a GCS joystick
(MANUAL_CONTROL, RC_CHANNELS_OVERRIDE aimed at the vehicle), see mavid.live.extract. Time is the
vehicle's time_boot_ms [s]; messages without it (VFR_HUD, MANUAL_CONTROL) take the latest
vehicle time.

Flight modes and phases: the one mapping of `mavid analyze` (mavid.modes): a channel's samples
go to its estimator only while it is a second-order link of its stick in the vehicle's current
mode (HEARTBEAT.custom_mode), armed and airborne (EXTENDED_SYS_STATE), past a takeoff
(mavid.modes.live.ModeTracker); a change of link (another mode's physics) restarts the channel.
Rows carry the mode, the link and the expected_k of the vehicle's parameters (PARAM_VALUE: the
session asks for them and AUTOPILOT_VERSION once the vehicle is found, `outgoing`), and a k that
contradicts it is untrustworthy; the offline fits (drop report) narrow the channels with the
modes and airborne time seen on the link as analyze narrows a log's.

Whose message counts is mavid.live.provenance's rule (the chosen vehicle's autopilot component,
commands aimed at it); reboots are mavid.live.reboot's per-component decision (the clock back
and staying back, or a boot announced; a stale frame is skipped): estimators and buffers
restart, a drop report already made is kept. Rows carry analyze's trust rules
(mavid.identify.outcome.parameter_warnings) and, when not identifiable, a precise reason.

Drop: a release the vehicle confirms (an accepted COMMAND_ACK of a release command aimed at it,
dated by the command, or a release STATUSTEXT from it) gives the time; otherwise the offline
search over the buffered samples (mavid.drop.analyse_drop, as `mavid analyze` searches a log)
finds it, places it and backs it with a channel's significant shift.
The search runs on an online alarm (mavid.detect.OnlineChangeDetector, the cue), every
WARMUP_EVERY s while a channel's cue is still learning its reference, and every SEARCH_EVERY s
in any case (the cue is weak in a slow log), over the last SEARCH_WINDOW s; a detected drop is
placed again on the data that follow (REFINE_EVERY, a "drop" event with "revised"), and the
final report (and a reboot) searches once more on everything received. A search (or the
report at a logged release) takes up to seconds: with background=True (`mavid live`) it runs
in a worker thread on a snapshot of the buffers (mavid.live.search.Search), one at a time,
and its events come from tick() (or the next handle()) once it is done; without (a replay)
it runs inside handle(), so a replay gives the same events at the same vehicle times.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mav

from mavid.channels import CHANNELS, RATE_CHANNELS, Channel
from mavid.channels.spec import AXES, SPEC
from mavid.detect import DetectorConfig, OnlineChangeDetector
from mavid.drop import analyse_drop, payload_servos
from mavid.errors import ChannelError
from mavid.live.extract import STICK_MESSAGES, LiveExtractor
from mavid.live.provenance import FOR_VEHICLE, IGNORED, VEHICLE, Provenance, ReleaseRule
from mavid.live.reboot import REBOOT, STALE, RebootDetector
from mavid.live.rows import channel_row
from mavid.live.search import Search, Worker
from mavid.logs.tlog_write import message_record as tlog_record  # noqa: F401  (loop, tests)
from mavid.modes.gate import Context, gate_channels
from mavid.modes.links import Link
from mavid.modes.live import ModeTracker
from mavid.online import OnlineConfig, OnlineEstimator

#: SVF bandwidth [rad/s] per channel (near 1/T of a small multicopter).
BANDWIDTH = {"roll": 4.0, "pitch": 4.0, "yaw_rate": 6.0, "altitude": 1.2, "climb_rate": 1.5,
             "vx": 1.3, "vy": 1.3, "roll_rate": 6.0, "pitch_rate": 6.0}
CONFIRM_EVERY = 5.0  # s between offline confirmations of online alarms
#: Offline searches without a cue: every SEARCH_EVERY s (the online cue is weak in slow logs:
#: at 10 Hz its 4 s memory holds 40 samples; it cued 10 of 72 bench drops, and live reported
#: 12 of 48). Searches in flight look at the last SEARCH_WINDOW s (a bounded cost however
#: long the flight: a change is seen in several windows after it); the final one at all.
SEARCH_EVERY = 20.0
SEARCH_WINDOW = 120.0
#: After a detected drop the search runs again every REFINE_EVERY s for REFINE_FOR s: the
#: first one sees a few seconds after the change, the later ones place it on more data.
REFINE_EVERY = 10.0
REFINE_FOR = 60.0
WARMUP_EVERY = 10.0  # s between offline searches while an excited channel's cue has no reference
WARMUP_LIMIT = 90.0  # s of a channel's samples after which its cue alone triggers searches
MIN_SAMPLES = 20  # samples of a channel before it goes into a drop report
PRELOCK = 5000  # messages kept from before the vehicle's first HEARTBEAT
REQUEST_EVERY = 3.0  # s between (at most REQUEST_TRIES) requests of the vehicle's identity
REQUEST_TRIES = 3


def new_detector(name: str) -> OnlineChangeDetector:
    """The online change detector live runs on channel `name` (its cue for the offline search)."""
    return OnlineChangeDetector(DetectorConfig(bandwidth=BANDWIDTH[name]))


@dataclass
class ChannelState:
    """One channel's estimator and detector (the samples are kept by the extractor)."""

    name: str
    est: OnlineEstimator
    det: OnlineChangeDetector
    link: Link | None = None  # what the samples fed so far were flown as (mode, expected_k)
    n: int = 0
    n_gated: int = 0  # samples left out: not a link in the mode, not airborne, a transient
    n_excited: int = 0  # samples the estimator took (stick moving, past its warm-up)
    t_last: list[float] | None = None  # the last sample times [s] (the sample step)
    t_first: float | None = None  # the first sample's time [s]


class LiveSession:
    """Everything a live connection keeps (see module docstring)."""

    def __init__(self, forgetting_time: float = 20.0, detect: bool = True,
                 threshold: float | None = None, extractor: LiveExtractor | None = None,
                 sysid: int | None = None, background: bool = False):
        self.forgetting_time = forgetting_time
        self.detect = detect
        self.threshold = threshold
        self.x = extractor if extractor is not None else LiveExtractor()
        self.prov = Provenance(sysid)
        self.clocks = RebootDetector()
        self.release = ReleaseRule()
        self.reports: list[dict] = []
        self.reboot_events: list[dict] = []
        self.n_messages = 0
        self.n_reboots = 0
        self.n_stale = 0  # vehicle frames from before its current time line (skipped)
        self.n_searches = 0  # offline drop searches run, and their CPU time [s]
        self.search_seconds = 0.0
        self.search_errors: list[str] = []  # what the worker's searches raised
        self.last_vehicle_wall: float | None = None  # wall time [s] of its last message
        self._prelock: deque = deque(maxlen=PRELOCK)
        self.modes = ModeTracker()  # fed with the chosen vehicle's messages only
        self._asked: list[float] = []  # wall times [s] of the identity requests
        self._version = False  # the vehicle's AUTOPILOT_VERSION arrived
        # background: searches and drop reports run in a worker thread (a live link; see
        # Search), else inside handle() (a replay: the same events at the same vehicle time)
        self.worker = Worker(background)
        self._boot = 0  # boot generation: a search of an earlier boot is dropped
        self._new_boot()

    def _new_boot(self) -> None:
        self._boot += 1
        self.x.reset()
        self.modes.reset()
        self.channels: dict[str, ChannelState] = {}
        self.drop_t: float | None = None
        self.drop_source = ""
        self.drop_detail = ""
        self._last_confirm = -math.inf
        self._pending_alarm = False
        self._t_detected = math.nan  # vehicle time [s] of the search that first detected
        self._detected = None  # its latest analysis (mavid.drop.DropAnalysis)
        self._unbacked_since = math.nan  # first search that detected but could not back
        self._searched_final = False

    def _state(self, name: str) -> ChannelState:
        st = self.channels.get(name)
        if st is None:
            st = self.channels[name] = self._new_state(name)
        return st

    def _new_state(self, name: str) -> ChannelState:
        lam = BANDWIDTH[name]
        est = OnlineEstimator(OnlineConfig(bandwidth=lam, forgetting_time=self.forgetting_time))
        return ChannelState(name, est, new_detector(name))

    def vehicle(self) -> dict | None:
        """The chosen vehicle {sysid, compid, type} or None before its first heartbeat."""
        if not self.prov.chosen:
            return None
        return {"sysid": self.prov.sysid, "compid": self.prov.compid,
                "type": self.x.vehicle_type}

    def outgoing(self, wall: float) -> list:
        """What a ground station asks a vehicle it has just found (the loop sends it): its
        parameters (PARAM_REQUEST_LIST: RC calibration, the modes' expected_k) and
        AUTOPILOT_VERSION (its identity: the mavid SITL's plants vs a real autopilot's modes),
        again every REQUEST_EVERY s until both came, at most REQUEST_TRIES times."""
        if not self.prov.chosen or (self.x.params and self._version) or \
                len(self._asked) >= REQUEST_TRIES or \
                (self._asked and wall - self._asked[-1] < REQUEST_EVERY):
            return []
        self._asked.append(wall)
        sysid, comp = self.prov.sysid, self.prov.compid
        out = [mav.MAVLink_command_long_message(sysid, comp, mav.MAV_CMD_REQUEST_MESSAGE, 0,
                                                mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0,
                                                0, 0, 0)]
        if not self.x.params:
            out.append(mav.MAVLink_param_request_list_message(sysid, comp))
        return out

    def flight(self) -> dict:
        """The vehicle's current mode, arming and airborne state (mavid.modes.live)."""
        m = self.modes
        return {"mode": m.mode, "family": m.family, "armed": m.armed, "airborne": m.airborne,
                "landed_state": m.landed_state}

    # -- messages ---------------------------------------------------------------------------
    def handle(self, msg, wall: float | None = None) -> list[dict]:
        """Process one pymavlink message received at wall [s; default: now, monotonic];
        returns events ({"event": "drop", ...}, {"event": "reboot", ...})."""
        if msg is None or msg.get_type() == "BAD_DATA":
            return []
        wall = time.monotonic() if wall is None else wall
        self.n_messages += 1
        events = self.tick() if self.worker.busy else []
        verdict = self.prov.classify(msg)
        if not self.prov.chosen:
            # before the vehicle's first HEARTBEAT nobody is known to be the vehicle: keep the
            # messages, and take the vehicle's own once it is chosen (a tlog starts with its
            # parameters and the first samples before a heartbeat)
            self._prelock.append((msg, wall))
            return events
        if self._prelock:
            early, self._prelock = self._prelock, deque(maxlen=PRELOCK)
            for m, w in early:
                self.prov.talker(m).seen -= 1  # counted again by classify
                self._process(m, self.prov.classify(m), w, events)
        self._process(msg, verdict, wall, events)
        return events

    def _process(self, msg, verdict: str, wall: float, events: list[dict]) -> None:
        key = (msg.get_srcSystem(), msg.get_srcComponent())
        typ = msg.get_type()
        if typ == "HEARTBEAT":
            self.clocks.heartbeat(key, msg.system_status)
            if verdict == VEHICLE:
                self.x.sysid, self.x.vehicle_type = self.prov.sysid, int(msg.type)
        tb = getattr(msg, "time_boot_ms", None)
        clock = self.clocks.feed(key, tb * 1e-3, wall) if tb is not None else None
        if clock == REBOOT and verdict != VEHICLE:
            self.prov.talker(msg).reboots += 1  # another component's own clock: listed only
        if verdict == IGNORED:
            return
        if verdict == VEHICLE:
            self.last_vehicle_wall = wall
            if clock == STALE:
                self.n_stale += 1
                return
            if clock == REBOOT:
                self._reboot(tb * 1e-3, events)
            if tb is not None and not tb * 1e-3 <= self.x.t_boot:
                self.x.t_boot = tb * 1e-3
        if verdict == VEHICLE:
            self.modes.update(msg, self.x.time(msg))
            self._version = self._version or typ == "AUTOPILOT_VERSION"
        if typ == "PARAM_VALUE" and verdict == VEHICLE:
            self.x.feed(msg)
            self.release.servos = payload_servos(self.x.params)
            return
        rel = self.release.feed(verdict, msg, self.x.t_boot)
        if rel is not None and self.drop_t is None:
            self._set_drop(rel.t, "event", rel.detail, events)
        if verdict == FOR_VEHICLE and typ not in STICK_MESSAGES:
            return
        for name, t, u, y in self.x.feed(msg):
            st = self._gate(name, t)
            if st is None:
                continue
            st.est.update(t, u, y)
            st.n += 1
            st.n_excited += not st.est.gated
            st.t_last = (st.t_last or [])[-49:] + [t]
            st.t_first = t if st.t_first is None else st.t_first
            if self.detect and self.drop_t is None and st.det.update(t, u, y) is not None:
                self._pending_alarm = True
        if self.detect and self._search_due():
            self._confirm(events)

    def _search_due(self) -> bool:
        """Whether the offline search runs now: an online alarm (every CONFIRM_EVERY s at
        most), a channel's cue still warming up (WARMUP_EVERY), the periodic search
        (SEARCH_EVERY); after a detection, its refinement (REFINE_EVERY)."""
        if self.worker.busy:  # one search at a time
            return False
        t = self.x.t_boot
        since = t - self._last_confirm
        if self.drop_t is not None:
            return (self.drop_source == "detected" and t - self._t_detected <= REFINE_FOR
                    and since >= REFINE_EVERY)
        if self._pending_alarm and since >= CONFIRM_EVERY or \
                self._warming() and since >= WARMUP_EVERY:
            return True
        return since >= SEARCH_EVERY and any(st.n_excited > 0 for st in self.channels.values())

    def _warming(self) -> bool:
        """Some channel took excited samples but its online test has no reference yet (the
        first ~30 s of excitation; from WARMUP_EVERY to WARMUP_LIMIT s of a channel's samples:
        less could not hold a change the search can see): then the offline search runs every
        WARMUP_EVERY s."""
        t = self.x.t_boot
        return any(st.n_excited > 0 and not getattr(st.det, "ready", True)
                   and st.t_first is not None and WARMUP_EVERY <= t - st.t_first < WARMUP_LIMIT
                   for st in self.channels.values())

    def _gate(self, name: str, t: float) -> ChannelState | None:
        """The channel's state when its sample at t [s] is to be fed (mavid.modes.live: a
        second-order link of its stick in the current mode, airborne, past a takeoff), else
        None (counted). A new link (another kind or expected_k: another mode's physics)
        restarts the channel's estimator and detector: a mode change is no payload drop."""
        usable = self.modes.usable(name, t)
        if name not in CHANNELS and not usable and name not in self.channels:
            return None  # the rate channels exist only where a mode makes them links
        st = self._state(name)
        if not usable:
            st.n_gated += 1
            return None
        lk = self.modes.link(name)
        if st.link is not None and (st.link.kind, st.link.expected_k) != (lk.kind,
                                                                          lk.expected_k):
            fresh = self.channels[name] = self._new_state(name)
            fresh.n_gated = st.n_gated
            st = fresh
        st.link = lk
        return st

    def _reboot(self, t_new: float, events: list[dict]) -> None:
        """The vehicle rebooted: keep its drop report, restart estimators and buffers."""
        self.n_reboots += 1
        t_old = self.x.t_boot
        events += self.settle()
        if self.detect and self.drop_source != "event":
            self._confirm([], final=True)  # the old boot's last search, on all its data
        if self.drop_t is not None:
            self.reports.append(self.report(final=True) or {})
        self._new_boot()
        ev = {"event": "reboot", "n": self.n_reboots, "sysid": self.prov.sysid,
              "compid": self.prov.compid, "t_before": t_old if math.isfinite(t_old) else None,
              "t_after": t_new}
        self.reboot_events.append(ev)
        events.append(ev)

    def _set_drop(self, t: float, source: str, detail: str, events: list[dict]) -> None:
        self.drop_t, self.drop_source, self.drop_detail = t, source, detail
        if source == "event" and self.worker.background:  # its report: fitted in the worker
            self.worker.submit(Search(self._boot, self.channel_data(), {}, old=t,
                                      at=self.x.t_boot, t_event=t))
            return
        events.append({"event": "drop", "t": t, "source": source, "detail": detail,
                       "drop": self.report()})

    def _confirm(self, events: list[dict], final: bool = False) -> None:
        """Search the buffers offline as `mavid analyze` searches a log (mavid.drop: the change
        detected, placed, and backed by a channel's significant shift) and accept what it
        finds (Search, _finish); in the worker when the session has one and this is not the
        last search (final: on everything, at a reboot or the end)."""
        tic = time.perf_counter()
        self._last_confirm = self.x.t_boot
        self._pending_alarm = False
        since = None
        if not final:  # the last SEARCH_WINDOW s; around a detected drop, half a window before
            since = self.x.t_boot - SEARCH_WINDOW if self.drop_t is None else \
                self.drop_t - 0.5 * SEARCH_WINDOW
        skip = self.drop_t if self.drop_t is not None and not final and \
            self._detected is not None else None
        job = Search(self._boot, self.channel_data(since=since),
                     {} if self.threshold is None else {"threshold": self.threshold},
                     old=self.drop_t, at=self.x.t_boot, skip_near=skip)
        job.seconds = time.perf_counter() - tic
        if self.worker.background and not final:
            self.worker.submit(job)
        else:
            self._finish(job, job.run(), events)

    def _finish(self, job: Search, result: tuple, events: list[dict]) -> None:
        """Accept a finished search. A change detected but not yet backed (too little after
        it) is searched again CONFIRM_EVERY s later. Once found, it is placed again on the data
        since (a "drop" event with "revised" when the time moved; the shifts are fitted again
        when it moved by more than REFIT_MOVE s, and at the end). A search of an earlier boot,
        or one overtaken by a logged release, is dropped."""
        kind, a = result
        if job.t_event is not None:  # the report at a logged release
            if job.boot == self._boot:
                events.append({"event": "drop", "t": job.t_event, "source": self.drop_source,
                               "detail": self.drop_detail, "drop": self._report_of(a)})
            return
        self.n_searches += 1
        self.search_seconds += job.seconds
        if job.boot != self._boot or self.drop_t != job.old or kind != "analysed":
            return
        old = job.old
        if a is None or a.source != "detected":
            if old is None:  # detected, not yet backed: again soon, for REFINE_FOR s
                if math.isnan(self._unbacked_since):
                    self._unbacked_since = job.at
                self._pending_alarm |= job.at - self._unbacked_since <= REFINE_FOR
            return
        self._detected = a
        if old is None:
            self._t_detected = job.at
        elif self.drop_source != "detected" or abs(a.t - old) <= 1e-6:
            return
        self._set_drop(a.t, "detected", a.detail, events)
        if old is not None:
            events[-1]["revised"] = {"t_before": old}

    def tick(self) -> list[dict]:
        """Events of the worker's searches that have finished (the live loop calls it every
        poll; handle() does too)."""
        return self._accept(self.worker.finished())

    def settle(self) -> list[dict]:
        """Wait for the worker's searches; their events (before a final search, and the
        live loop's last ones)."""
        return self._accept(self.worker.finished(wait=True))

    def _accept(self, done: list) -> list[dict]:
        """Events of finished (job, result) pairs; a search that raised is a "search_error"
        event (a live link goes on; a replay's inline search raises as before)."""
        events: list[dict] = []
        for job, result in done:
            if not isinstance(result, Exception):
                self._finish(job, result, events)
                continue
            self.n_searches += job.t_event is None
            self.search_errors.append(f"{type(result).__name__}: {result}")
            events.append({"event": "search_error", "t": job.at,
                           "error": self.search_errors[-1]})
        return events

    # -- read-outs --------------------------------------------------------------------------
    def channel_data(self, gate: bool = True,
                     since: float | None = None) -> dict[str, object]:
        """Every channel with enough samples as mavid.channels.Channel (built as `mavid
        analyze` builds it, from the samples received, or those at or after `since` [s]), or
        the ChannelError why not. gate: narrowed as analyze narrows a log's (mavid.modes.gate)
        by the modes and airborne time seen on the link (False: the mapping alone)."""
        out: dict[str, object] = {}
        for name, st in self.channels.items():
            if st.n + (st.n_gated if not gate else 0) < MIN_SAMPLES:
                continue
            try:
                ch = self.x.channel(name, since=since)
            except ChannelError as exc:
                out[name] = exc
                continue
            if ch is not None:
                out[name] = ch
        if gate:
            self._gate_offline([c for c in out.values() if isinstance(c, Channel)])
        return out

    def _gate_offline(self, built: list[Channel]) -> None:
        """The batch gate on live channels: the link's mode timeline and airborne time."""
        if not built:
            return
        end = max(float(c.t[-1]) for c in built)
        start = min(float(c.t[0]) for c in built)
        ctx = Context(self.modes.timeline(end), self.modes.phases_so_far(end, start), 0.0)
        sticks = {}
        for axis in AXES:
            b = self.x.buf.get(f"stick:{axis}")
            if b is not None and len(b.t) > 1:
                ser = b.series()
                sticks[axis] = (ser.t, ser.v)
        gate_channels(built, ctx, self.x.params, sticks)

    def rows(self) -> list[dict]:
        """Current estimate of every channel (OnlineEstimate.to_dict() plus name, samples, stick
        source, and analyze's trust verdict: trustworthy, warnings)."""
        out = []
        for name in CHANNELS + RATE_CHANNELS:
            st = self.channels.get(name)
            if st is None:
                continue
            out.append(channel_row(st, self.x.stick_source(SPEC[name][0]),
                                   st.link or self.modes.link(name)))
        return out

    def report(self, final: bool = False) -> dict | None:
        """The drop report now (None before any drop); post values use what has arrived."""
        if self.drop_t is None:
            return None
        if self.drop_source == "detected" and self._detected is not None:
            a = self._detected  # the latest search's analysis (final: on everything received)
        else:
            a = analyse_drop(None, self.channel_data(), t_drop=self.drop_t)
        return self._report_of(a, final)

    def _report_of(self, a, final: bool = False) -> dict | None:
        """The drop report of analysis a (mavid.drop.DropAnalysis or None)."""
        if a is None:
            return None
        d = a.to_dict()
        d["source"] = self.drop_source
        d["detail"] = self.drop_detail
        d["clock"] = "vehicle time since boot [s]"
        d["final"] = final
        return d

    def final_report(self) -> dict:
        """Everything at the end: estimates, drop reports (one per boot with a drop). Without
        a logged release the offline search runs once more on everything received (what
        `mavid analyze` of the link's tlog would search)."""
        self.settle()
        self.worker.close()  # later searches (more messages) run in handle()
        if self.detect and not self._searched_final and self.drop_source != "event":
            self._searched_final = True
            self._confirm([], final=True)
        reports = [r for r in self.reports if r]
        last = self.report(final=True)
        if last:
            reports.append(last)
        return {"messages": self.n_messages, "vehicle": self.vehicle(),
                "flight": self.flight(), "modes": self.modes.timeline().to_dict(),
                "reboots": self.n_reboots, "reboot_events": self.reboot_events,
                "stale_frames": self.n_stale, "others": self.prov.others(),
                "searches": {"n": self.n_searches, "seconds": self.search_seconds,
                             "errors": self.search_errors},
                "channels": self.rows(), "drop": reports[-1] if reports else None,
                "drops": reports}
