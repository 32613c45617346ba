"""Files of the frequency view for a directory of results (`mavid demo`): the figures and
JSON of the measured responses, the before/after comparison of a drop and the retune advice."""

from __future__ import annotations

import json
from pathlib import Path

from mavid.frequency.beforeafter import columns, from_drop, pairs_to_dict
from mavid.frequency.plots import save_response_figure
from mavid.frequency.report import channel_items
from mavid.retune import firmware_of, retune


def write_outputs(report, out: Path, plots: bool = True) -> tuple[list[str], list[Path]]:
    """(lines to print, files written): frequency.json/.png, and with a drop
    drop_frequency.png and retune.json."""
    from mavid.analysis import json_safe

    out = Path(out)
    written: list[Path] = []
    lines: list[str] = []
    items = channel_items(report)
    doc = {"channels": [{"title": it.title, **it.info} for it in items],
           "responses": {it.title: it.response.to_dict() for it in items
                         if it.response is not None}}
    (out / "frequency.json").write_text(json.dumps(json_safe(doc), allow_nan=False),
                                        encoding="utf-8")
    written.append(out / "frequency.json")
    if plots and items:
        cols = [(it.title, [("", it.response, it.model)]) for it in items[:6]]
        written.append(save_response_figure(cols, out / "frequency.png",
                                            "measured response, coherence and model"))
    an, chans = report.drop_analysis, report.channel_data
    if an is None or not chans:
        return lines, written
    pairs = from_drop(an, chans)
    rt = retune([p.shift for p in pairs], firmware_of(report.log), report.log.params)
    rdoc = {"drop_time": an.t, "channels": pairs_to_dict(pairs), "retune": rt.to_dict()}
    (out / "retune.json").write_text(json.dumps(json_safe(rdoc), allow_nan=False),
                                     encoding="utf-8")
    written.append(out / "retune.json")
    if plots and pairs:
        written.append(save_response_figure(columns(pairs[:6], ("before", "after")),
                                            out / "drop_frequency.png",
                                            f"before/after the drop at {an.t:.1f} s"))
    lines.append(f"retune advice ({rt.firmware}; advice only, nothing is written):")
    lines.extend("  " + ln for ln in rt.lines())
    return lines, written
