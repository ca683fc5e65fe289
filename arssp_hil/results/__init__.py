"""The results database: run directories indexed into SQLite or PostgreSQL.

The run directory stays the source of truth; the index is a copy that `arssp-hil runs index DIR…`
can always rebuild. `url.py` says which database, `schema.py` its tables and migrations,
`source.py` reads a run directory into rows, `database.py` writes and queries them, `cli.py` is
`arssp-hil runs` and the index update at the end of `arssp-hil run`. See docs/results.md.
"""
