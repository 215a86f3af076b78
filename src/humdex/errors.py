"""Exceptions of humdex.

Every error a user can cause (a bad file, a missing asset, a malformed packet) is a
`HumdexError`; the command line prints its message as one line and exits with status 2,
instead of a traceback.
"""


class HumdexError(Exception):
    """Base class of all errors humdex reports to the user."""


class AssetError(HumdexError):
    """A model, policy or data file is missing or fails verification."""


class ParseError(HumdexError):
    """An input file or message does not follow its format."""


class SkeletonError(HumdexError):
    """A source skeleton cannot be mapped onto the canonical human joints."""


class ConfigError(HumdexError):
    """A configuration file is missing, malformed or inconsistent."""
