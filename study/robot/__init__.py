"""study.robot package."""
