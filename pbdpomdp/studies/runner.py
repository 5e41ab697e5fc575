"""moved to pbdpomdp.studies.common.runner; kept until search.py moves"""
from pbdpomdp.studies.common.runner import Runner, Task

__all__ = ["Runner", "Task"]
