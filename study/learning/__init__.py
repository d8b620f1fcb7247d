"""study.learning package."""
