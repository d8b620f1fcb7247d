"""study.session package."""
