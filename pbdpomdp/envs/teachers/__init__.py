"""Ten simulated blindfolded teachers and the demonstration protocol of §4.3.1 (:mod:`.strategies`)."""
from pbdpomdp.envs.teachers.strategies import *  # noqa: F401,F403
from pbdpomdp.envs.teachers.strategies import __all__  # noqa: F401
