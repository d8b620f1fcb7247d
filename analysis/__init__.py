"""Analysis of stored haru-study data: tidy loading, within-subjects tests, tables, figures."""
