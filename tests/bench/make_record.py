"""tests/bench/make_record.py DB N — grow the small real record DB (made
by oyk-evolve) to at least N genomes, for the benchmarks, and print the
count.

Each copy of a genome gets a new UUID4 id (in genome_json too) and a
lineage row in its original's lineage, a little less fit than the
original, so lineage_best (each lineage's best) stays right. The indexes
of genomes and lineage are dropped meanwhile and made again, with the
migrations' own SQL.
"""
import sqlite3, sys
path, want = sys.argv[1], int(sys.argv[2])
c = sqlite3.connect(path, isolation_level=None)
c.executescript("PRAGMA journal_mode = OFF; PRAGMA synchronous = OFF;"
                "PRAGMA cache_size = -1000000; PRAGMA temp_store = MEMORY;")
have = c.execute("SELECT count(*) FROM genomes").fetchone()[0]
orphans = c.execute("SELECT count(*) FROM genomes g WHERE NOT EXISTS "
                    "(SELECT 1 FROM lineage l WHERE l.genome_id = g.id)"
                    ).fetchone()[0]
if have == 0 or orphans:
    sys.exit(f"{have} genomes, {orphans} without lineage")
copies = max(0, -(-(want - have) // have))
idx = c.execute("SELECT name, sql FROM sqlite_master WHERE type = 'index' "
                "AND tbl_name IN ('genomes', 'lineage') AND sql IS NOT NULL"
                ).fetchall()
c.execute("BEGIN")
for name, _ in idx:
    c.execute(f'DROP INDEX "{name}"')
c.execute("CREATE TEMP TABLE base AS SELECT g.rowid AS r, g.*, l.root_id, "
          "l.label, l.born_generation FROM genomes g JOIN lineage l ON "
          "l.genome_id = g.id ORDER BY g.rowid")
c.execute("CREATE TEMP TABLE map AS WITH RECURSIVE k(i) AS (SELECT 1 "
          "UNION ALL SELECT i + 1 FROM k WHERE i < ?) SELECT b.id AS oid, "
          "lower(hex(randomblob(16))) AS h, k.i AS i FROM k, base b "
          "ORDER BY k.i, b.r", (copies,))
# version 4, RFC 4122 variant, as oyk_id_new makes them
c.execute("UPDATE map SET h = substr(h, 1, 12) || '4' || substr(h, 14, 3) "
          "|| substr('89ab', 1 + unicode(substr(h, 17, 1)) % 4, 1) || "
          "substr(h, 18)")
c.execute("INSERT INTO genomes (id, run_id, parent_id, generation, fitness, "
          "n_segments, n_joints, genome_json, created_at) SELECT m.h, "
          "b.run_id, b.parent_id, b.generation, b.fitness - abs(b.fitness) "
          "* ((m.i * 7919 + b.r) % 1000) / 2000.0 - 1e-9 * m.i, "
          "b.n_segments, b.n_joints, replace(b.genome_json, b.id, m.h), "
          "b.created_at FROM map m JOIN base b ON b.id = m.oid "
          "ORDER BY m.rowid")
c.execute("INSERT INTO lineage (genome_id, run_id, root_id, label, "
          "born_generation) SELECT m.h, b.run_id, b.root_id, b.label, "
          "b.born_generation FROM map m JOIN base b ON b.id = m.oid "
          "ORDER BY m.rowid")
for _, sql in idx:
    c.execute(sql)
c.execute("COMMIT")
c.execute("PRAGMA journal_mode = WAL")  # as oyk-evolve leaves it
got = c.execute("SELECT count(*) FROM genomes").fetchone()[0]
lin = c.execute("SELECT count(*) FROM lineage").fetchone()[0]
if got < want or lin != got:
    sys.exit(f"{got} genomes, {lin} lineage rows (wanted {want})")
print(got)
