"""tests/bench/grow_trajectories.py DB N — grow a small recorded record DB
(oyk-evolve --record-trajectories) to at least N trajectories, for the
benchmarks, and print the count.

Each copy of a genome gets a new UUID4 id (in genome_json too), a lineage
row in its original's lineage and a copy of its original's trajectory
(blob and hash: the same samples), so every export reads and decodes N
real blobs.
"""
import sqlite3, sys
path, want = sys.argv[1], int(sys.argv[2])
c = sqlite3.connect(path, isolation_level=None)
c.executescript("PRAGMA journal_mode = OFF; PRAGMA synchronous = OFF;"
                "PRAGMA cache_size = -1000000; PRAGMA temp_store = MEMORY;")
have = c.execute("SELECT count(*) FROM trajectories").fetchone()[0]
if have == 0:
    sys.exit("no trajectories to grow from")
copies = max(0, -(-(want - have) // have))
c.execute("BEGIN")
c.execute("CREATE TEMP TABLE base AS SELECT t.rowid AS r, g.*, l.root_id, "
          "l.label, l.born_generation FROM trajectories t JOIN genomes g ON "
          "g.id = t.genome_id JOIN lineage l ON l.genome_id = g.id "
          "ORDER BY t.rowid")
c.execute("CREATE TEMP TABLE map AS WITH RECURSIVE k(i) AS (SELECT 1 "
          "UNION ALL SELECT i + 1 FROM k WHERE i < ?) SELECT b.id AS oid, "
          "lower(hex(randomblob(16))) AS h FROM k, base b ORDER BY k.i, b.r",
          (copies,))
c.execute("UPDATE map SET h = substr(h, 1, 12) || '4' || substr(h, 14, 3) "
          "|| substr('89ab', 1 + unicode(substr(h, 17, 1)) % 4, 1) || "
          "substr(h, 18)")
c.execute("INSERT INTO genomes (id, run_id, parent_id, generation, fitness, "
          "n_segments, n_joints, genome_json, created_at) SELECT m.h, "
          "b.run_id, b.parent_id, b.generation, b.fitness, b.n_segments, "
          "b.n_joints, replace(b.genome_json, b.id, m.h), b.created_at "
          "FROM map m JOIN base b ON b.id = m.oid ORDER BY m.rowid")
c.execute("INSERT INTO lineage (genome_id, run_id, root_id, label, "
          "born_generation) SELECT m.h, b.run_id, b.root_id, b.label, "
          "b.born_generation FROM map m JOIN base b ON b.id = m.oid "
          "ORDER BY m.rowid")
c.execute("INSERT INTO trajectories (genome_id, run_id, generation, hz, "
          "n_joints, n_samples, fitness, sha256, data) SELECT m.h, t.run_id, "
          "t.generation, t.hz, t.n_joints, t.n_samples, t.fitness, t.sha256, "
          "t.data FROM map m JOIN trajectories t ON t.genome_id = m.oid "
          "ORDER BY m.rowid")
c.execute("COMMIT")
c.execute("PRAGMA journal_mode = WAL")
print(c.execute("SELECT count(*) FROM trajectories").fetchone()[0])
