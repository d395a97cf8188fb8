"""The two exceptions a node's start and callbacks raise (re-exported by owc_common.node_params).

Their own module so that owc_common.world can raise ParamError without importing node_params,
which imports world inside ``declare``: no import circle.
"""


class ParamError(ValueError):
    """A bad node parameter: the message names the parameter and what is allowed."""


class Finished(Exception):
    """Raised from a callback when a node has done its work (e.g. the sim ran its episodes)."""
