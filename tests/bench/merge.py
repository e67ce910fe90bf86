#!/usr/bin/python3
"""Merge oyk records into one, as if their runs had been evolved into one
record one after the other (run ids renumbered in order): the runs, their
settings, generations, genomes, populations, checkpoints and lineage.
Embodiments, keys, trajectories and sustain measures are left out. For
the benchmarks only (liveliness.sh: the World on several runs at once).

    /usr/bin/python3 tests/bench/merge.py OUT.db IN.db ...

OUT.db is made with the first record's schema (a copy of it), so every
input must be of the same schema version.
"""
import shutil
import sqlite3
import sys

TABLES = ["runs", "run_settings", "generations", "genomes", "populations",
          "checkpoints", "lineage", "lineage_best"]


def main():
    if len(sys.argv) < 3:
        sys.exit("usage: merge.py OUT.db IN.db ...")
    out, first, rest = sys.argv[1], sys.argv[2], sys.argv[3:]
    shutil.copyfile(first, out)
    db = sqlite3.connect(out)
    version = db.execute("PRAGMA user_version").fetchone()[0]
    for t in ("trajectories", "sustain", "embed_sessions", "api_keys", "workspaces"):
        db.execute(f"DELETE FROM {t}")
    for path in rest:
        db.execute("ATTACH ? AS src", (path,))
        v = db.execute("PRAGMA src.user_version").fetchone()[0]
        if v != version:
            sys.exit(f"merge.py: {path} has schema version {v}, {first} {version}")
        off = db.execute("SELECT coalesce(max(id), 0) FROM runs").fetchone()[0]
        for t in TABLES:
            cols = [r[1] for r in db.execute(f"PRAGMA src.table_info({t})")]
            sel = [f"{c} + {off}" if c == "run_id" or (t == "runs" and c == "id") else
                   "NULL" if c == "id" and t == "generations" else c for c in cols]
            db.execute(f"INSERT INTO main.{t} ({', '.join(cols)}) "
                       f"SELECT {', '.join(sel)} FROM src.{t}")
        db.commit()
        db.execute("DETACH src")
    db.execute("VACUUM")
    db.close()


main()
