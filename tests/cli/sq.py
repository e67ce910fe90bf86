#!/usr/bin/python3
"""Print the rows of one SQL query, columns joined by '|'.

Like `sqlite3 DB SQL`, but reals are printed exactly (Python's repr: the
shortest text that reads back as the same double, as oyk prints them).
The sqlite3 shell's own printf rounds at 15-17 digits, which would hide
or invent differences in the last bit.
"""
import signal
import sqlite3
import sys

signal.signal(signal.SIGPIPE, signal.SIG_DFL)  # quiet under `| head`

db, sql = sys.argv[1], sys.argv[2]
con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
for row in con.execute(sql):
    print("|".join("" if v is None else repr(v) if isinstance(v, float) else str(v)
                   for v in row))
