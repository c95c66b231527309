"""The gait chain (Song 2004) as a package; the next commit splits it into one module per concern."""

from jaxkin.mechanisms.gait_chain.dynamics import *  # noqa: F403
from jaxkin.mechanisms.gait_chain.dynamics import FOOT_LENGTH_DEFAULT, SEGMENT_KEYS, __all__  # noqa: F401
