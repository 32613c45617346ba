"""Frequency-domain view of a channel: measured response with coherence (welch), the model
checked against it and the loop figures (check), SYSID chirps as inputs (sysid)."""

from mavid.frequency.check import (
    ModelCheck,
    bandwidth,
    check_model,
    loop_figures,
    measured_bandwidth,
    model_response,
)
from mavid.frequency.welch import FrequencyResponse, estimate

__all__ = ["FrequencyResponse", "ModelCheck", "bandwidth", "check_model", "estimate",
           "loop_figures", "measured_bandwidth", "model_response"]
