"""Scenario files with a scripted stick programme, for tests that need every channel flown
across a payload drop (the bundled pilot flies the channels one at a time)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def write_scripted_scenario(folder: Path, name: str, duration: float, drop_time: float,
                            event: bool, seed: int, start: float = 0.5,
                            max_hold: float = 2.5) -> Path:
    """Roll, pitch and throttle get random steps (+-0.3) held 0.8..max_hold s from `start` [s];
    the scenario file `name`.toml and its programme CSV are written into `folder`."""
    rng = np.random.default_rng(seed)
    rows = []
    for axis in ("roll", "pitch", "throttle"):
        t = start
        while t < duration:
            rows.append((t, axis, rng.uniform(-0.3, 0.3)))
            t += rng.uniform(0.8, max_hold)
    rows.sort()
    prog = folder / f"{name}.csv"
    prog.write_text("t,channel,value\n" + "".join(f"{t:.2f},{a},{v:.3f}\n" for t, a, v in rows))
    sc = folder / f"{name}.toml"
    sc.write_text(f'name = "{name}"\nduration = {duration}\ndrop_time = {drop_time}\n'
                  f"drop_event_in_log = {'true' if event else 'false'}\n"
                  f'[pilot]\nmode = "programme"\nprogramme = "{prog.name}"\n')
    return sc
