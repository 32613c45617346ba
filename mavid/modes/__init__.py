"""Flight modes, what the pilot's stick commands in each, and the flight phases a fit may use.

- `mode_timeline(log)`: the modes of a log over time (`timeline`);
- `link_for(family, mode, channel, params)`: whether a channel is a second-order link of its
  stick in that mode and the static gain k the log's own parameters predict (`links`);
- `flight_phases(...)`: the airborne, armed stretches outside takeoff/landing transients
  (`phases`).
"""

from mavid.modes.links import Link, link_for, plausibility
from mavid.modes.names import family_of, mode_name, px4_heartbeat_mode
from mavid.modes.timeline import ModeSpan, ModeTimeline, mode_timeline

__all__ = ["Link", "ModeSpan", "ModeTimeline", "family_of", "link_for", "mode_name",
           "mode_timeline", "plausibility", "px4_heartbeat_mode"]
