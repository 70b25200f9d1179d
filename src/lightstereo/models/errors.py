"""The error raised for weights that cannot be read or do not fit (shared by ``weights`` and ``registry``)."""


class CheckpointError(ValueError):
    """A weights file that is unreadable, or does not fit the network it is loaded into."""
