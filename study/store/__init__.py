"""study.store package."""
