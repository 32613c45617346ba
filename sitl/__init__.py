"""sitl: a SITL-style simulated multicopter of second-order channels that speaks real MAVLink 2.

Python API:
    record(scenario="payload-drop", seed=0, path="f.tlog") -> truth dict (writes the .tlog and
        f.tlog.truth.json); simulate(...) -> Flight (truth + per-step stick/output arrays);
    Autopilot + Simulator + UdpOut/TcpServer for a live vehicle (see sitl.realtime).
Command line: `python -m sitl --help` or `mavid sim --help`.
"""

import mavid.threads  # noqa: F401  (first: one BLAS thread, before numpy loads)
from sitl.lockstep import Flight, record, simulate
from sitl.scenario import Scenario, list_scenarios, load_scenario, resolve
from sitl.tlog import truth_path

__all__ = ["Flight", "Scenario", "list_scenarios", "load_scenario", "record", "resolve",
           "simulate", "truth_path"]
