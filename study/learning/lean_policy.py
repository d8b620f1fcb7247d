"""Old names kept for what refers to them by module path; the code is ``study.learning.rollout``'s.

- ``LeanPolicy``: model zips saved before the rollout path became one module (the shipped
  ``models/*.zip`` among them) name their ``policy_class`` as ``study.learning.lean_policy.LeanPolicy``
  in their pickled ``data``, and SB3's ``PPO.load`` looks it up here.
- ``lean_forward``: ``study/learning/human_reward.py`` still imports it from here; that file is
  being changed on another branch, and its import moves when that change lands.
"""

from study.learning.rollout import LeanPolicy, lean_forward

__all__ = ["LeanPolicy", "lean_forward"]
