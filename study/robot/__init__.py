"""Haru's expressive behaviour: emotions and speech on game events, with pluggable backends."""

from study.robot.robot import EVENTS, Emotion, Robot, RobotBackend, load_lines

__all__ = ["EVENTS", "Emotion", "Robot", "RobotBackend", "load_lines"]
