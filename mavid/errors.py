"""User-facing errors: each names the problem and the file/field; the CLI prints them without a
traceback."""


class MavidError(Exception):
    """Base of every error caused by the user's input (bad file, bad data, untrustworthy fit)."""


class DataError(MavidError, ValueError):
    """Input arrays are unusable: NaN/inf, non-monotonic or non-uniform time, too few samples."""


class LogFormatError(MavidError):
    """A log file is truncated, corrupt or of an unknown format."""


class ChannelError(MavidError):
    """A channel cannot be extracted from a log (missing messages or fields)."""


class IdentificationError(MavidError):
    """The data do not determine the model (no excitation, singular sums, T^2 <= 0 ...)."""
