"""The study store: one SQLite database per study (``db``), writes (``records``), reads (``read``)."""
