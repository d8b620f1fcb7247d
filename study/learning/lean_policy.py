"""An old name kept for model zips: the code is ``study.learning.rollout``'s.

Model zips saved before the rollout path became one module (the shipped ``models/*.zip`` among
them) name their ``policy_class`` ``study.learning.lean_policy.LeanPolicy`` in their pickled
``data``, and SB3's ``PPO.load`` looks it up here.
"""

from study.learning.rollout import LeanPolicy

__all__ = ["LeanPolicy"]
