"""
Exceptions raised on purpose by ahbm_ros.

Every error the package raises deliberately derives from :class:`AhbmError`, so
callers (the CLI, the nodes) can tell a reported problem from a bug.
"""


class AhbmError(Exception):
    """Base class of the errors ahbm_ros raises on purpose."""


class ConfigError(AhbmError):
    """
    A configuration file or value is missing, malformed or out of range.

    The message names the file, the dotted field and the bad value, e.g.
    ``config/ahbm_control.yaml: controllers.head.t_ne: must be > 0, got -0.1``.
    """
