"""mavid: identification of second-order UAV motion-channel models from pilot input and response."""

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
