"""Where to plug the real Haru robot's SDK.

The platform talks to Haru only through the ``RobotBackend`` protocol
(``express(emotion)`` and ``say(text)``, both returning at once). To drive the real
robot, write a class with those two methods in your own module, for example::

    # my_lab/haru_backend.py
    class HaruBackend:
        def __init__(self):
            self.client = haru_sdk.connect("haru.local")      # your SDK
        def express(self, emotion):
            self.client.play_routine(ROUTINES[emotion.value])  # non-blocking call
        def say(self, text):
            self.client.tts(text)

and name it on the command line: ``haru play --robot my_lab.haru_backend:HaruBackend``.
``load_backend`` below imports it; the on-screen face and console keep working beside it.
Map the five ``Emotion`` values (neutral, happy, sad, excited, disappointed) onto the
robot's routines; the robot's calls must not block the 60 Hz game loop.
"""

from __future__ import annotations

import importlib

from study.robot.robot import RobotBackend

__all__ = ["load_backend"]


def load_backend(spec: str) -> RobotBackend:
    """Instantiate ``module:Class`` as a robot backend."""
    module_name, _, class_name = spec.partition(":")
    if not module_name or not class_name:
        raise ValueError(f"robot backend {spec!r} must look like 'package.module:ClassName'")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f"cannot import robot backend module {module_name!r}: {exc}") from exc
    cls = getattr(module, class_name, None)
    if cls is None:
        raise ValueError(f"module {module_name!r} has no class {class_name!r}")
    backend = cls()
    for method in ("express", "say"):
        if not callable(getattr(backend, method, None)):
            raise ValueError(f"{spec} lacks the method {method}(); see study/robot/sdk.py")
    return backend
