"""The study store: one database per study, a SQLite file (``sqlite``) or a PostgreSQL database
(``postgres``) behind one API (``db``); writes (``records``), reads (``read``), ``copy`` between them."""
