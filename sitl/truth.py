"""The simulated autopilot's ground truth of a flight (JSON-ready; written beside the .tlog)."""

from __future__ import annotations

from mavid.channels.spec import to_channel_units
from sitl.ids import MAVID_CHANNEL, OUTPUT_FIELD, RCMAP
from sitl.programme import StepPilot
from sitl.scenario import CHANNELS, KINDS, UNITS


class Truth:
    """Mixin: truth() of Autopilot."""

    # -- ground truth -------------------------------------------------------------------------
    def truth(self) -> dict:
        """Ground truth of this flight (JSON-ready)."""
        sc = self.sc
        d = self.dyn
        chans = {}
        for name in CHANNELS:
            spec = d.specs[name]
            pre, post = d.models[name]
            rc = int(self.params.value(RCMAP[spec.axis]))
            bias = sc.hold_alt if name == "altitude" else 0.0
            if d.wind is not None:  # the mean wind's force: y = F / stiffness at rest
                bias += pre.k * float(d.wind.mean[CHANNELS.index(name)])

            def desc(m, sign=spec.sign, bias=bias):
                return {"T": m.T, "zeta": m.zeta, "k": m.k * sign, "delay": m.delay,
                        "bias": bias}

            mavid_name = MAVID_CHANNEL[name]
            chans[name] = {
                "kind": KINDS[name], "units": UNITS[name], "axis": spec.axis,
                # mavid's name of this channel, and its response unit per SITL unit (k, bias)
                "mavid": {"channel": mavid_name,
                          "unit_factor": to_channel_units(mavid_name, UNITS[name])},
                "rc_channel": rc, "sign": spec.sign,
                "input": f"u = (RC_CHANNELS.chan{rc}_raw - 1500) / 500 (stick -1..1)",
                "output": OUTPUT_FIELD[name],
                "noise_std": spec.noise,
                "actuator_lag": spec.lag,
                "physical": {"inertia": spec.inertia, "damping": spec.damping,
                             "stiffness": spec.stiffness, "effectiveness": spec.effectiveness,
                             "arm": (spec.arm if spec.arm is not None else d.payload_arm)
                             if KINDS[name] == "angular" else None},
                "before": desc(pre),
                "after": desc(post if d.released else pre),
                "released_model": desc(post),
            }
        pil = self.pilot
        truth = {
            "format": "mavid-sitl-truth/1",
            "scenario": sc.name, "scenario_source": sc.source, "seed": self.seed,
            "sysid": self.sysid, "compid": self.compid, "uid": f"{self.uid:016x}",
            "start_time_unix": self.start_time, "duration": self.t, "dt": self.dt,
            "pilot": {"mode": self.pilot_mode, "rate_hz": 1.0 / (self.pilot_every * self.dt)},
            "drop": {"time": d.release_time, "scheduled_time": sc.drop_time,
                     "source": self.release_source, "event_in_log": bool(
                         self.release_source and "silent" not in self.release_source)},
            "payload": {"mass": d.payload_mass, "arm": d.payload_arm,
                        "servo": int(self.params.value("SIM_PLD_SERVO"))},
            "channels": chans,
            "events": self.events,
            "streams_hz": {k: (1.0 / v if v > 0 else 0.0) for k, v in self.interval.items()},
        }
        if d.wind is not None:
            truth["wind"] = d.wind.truth()
        if isinstance(pil, StepPilot):
            truth["pilot"]["operator"] = dict(pil.operator_params.__dict__)
            truth["pilot"]["references"] = pil.references()
            truth["pilot"]["segments"] = [{"channel": g.channel, "t0": g.t0, "t1": g.t1,
                                           "kind": g.kind} for g in pil.segments]
            truth["pilot"]["excitations"] = pil.excitations()
        return truth
