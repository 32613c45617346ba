"""mavid: identification of second-order UAV motion-channel models from pilot input and response."""

import mavid.threads  # noqa: F401  (first: one BLAS thread, before numpy loads)
from mavid.errors import (
    ChannelError,
    DataError,
    IdentificationError,
    LogFormatError,
    MavidError,
)
from mavid.model import SecondOrder

__version__ = "0.1.0"
__all__ = [
    "ChannelError",
    "DataError",
    "IdentificationError",
    "LogFormatError",
    "MavidError",
    "SecondOrder",
    "__version__",
]
