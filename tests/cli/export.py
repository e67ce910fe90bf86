"""CLI tests of oyk-export: every table x format against the record row by
row and value by value (JSON Lines through json, CSV through Python's csv
module, Parquet through two independent readers, DuckDB and hyparquet,
from tests/node_modules), the filters, bad input (exit 2), -o written
whole or not at all, a record being written by oyk-evolve meanwhile, a
closed stdout, the dataset card, and the figure of --plot generations.

Run with Debian's python3:  OYK_BIN=build/bin /usr/bin/python3 tests/cli/export.py
"""
import csv
import io
import json
import os
import re
import shutil
import stat
import sqlite3
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import lib  # noqa: E402  (the shared counters and checks)
from lib import ok, eq  # noqa: E402

BIN = os.environ["OYK_BIN"]
HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
TMP = tempfile.mkdtemp(prefix="oyk-export-test-")


def tool(*args, **kw):
    return subprocess.run([os.path.join(BIN, args[0])] + list(args[1:]),
                          capture_output=True, **kw)


def export(*args):
    return tool("oyk-export", *args)


def q(db, sql, *args):
    c = sqlite3.connect(db)
    try:
        return c.execute(sql, args).fetchall()
    finally:
        c.close()


# What each table must hold, by an independent query: (columns, types,
# nullable) and the rows in order.
TABLES = {
    "genomes": (
        [("id", "s", 0), ("run_id", "i", 0), ("parent_id", "s", 1),
         ("generation", "i", 0), ("fitness", "d", 0), ("n_segments", "i", 0),
         ("n_joints", "i", 0), ("created_at", "d", 0), ("lineage", "s", 0),
         ("genome_json", "j", 0)],
        "SELECT g.id, g.run_id, g.parent_id, g.generation, g.fitness, g.n_segments,"
        " g.n_joints, g.created_at, l.label, g.genome_json FROM genomes g, lineage l"
        " WHERE l.genome_id = g.id {where} ORDER BY g.rowid",
        {"run": "g.run_id", "generation": "g.generation", "fitness": "g.fitness",
         "lineage": "l.label"}),
    "generations": (
        [("run_id", "i", 0), ("generation", "i", 0), ("best_fitness", "d", 0),
         ("mean_fitness", "d", 0), ("finished_at", "d", 0)],
        "SELECT run_id, generation, best_fitness, mean_fitness, finished_at FROM"
        " generations WHERE 1 {where} ORDER BY run_id, generation",
        {"run": "run_id", "generation": "generation"}),
    "populations": (
        [("run_id", "i", 0), ("generation", "i", 0), ("slot", "i", 0),
         ("genome_id", "s", 0), ("fitness", "d", 0), ("origin", "s", 0)],
        "SELECT run_id, generation, slot, genome_id, fitness, origin FROM populations"
        " WHERE 1 {where} ORDER BY run_id, generation, slot",
        {"run": "run_id", "generation": "generation", "fitness": "fitness"}),
    "lineage": (
        [("genome_id", "s", 0), ("parent_id", "s", 1), ("root_id", "s", 0),
         ("label", "s", 0), ("depth", "i", 0), ("run_id", "i", 0),
         ("born_generation", "i", 0)],
        "SELECT l.genome_id, g.parent_id, l.root_id, l.label, g.generation, l.run_id,"
        " l.born_generation FROM genomes g, lineage l WHERE l.genome_id = g.id {where}"
        " ORDER BY g.rowid",
        {"run": "l.run_id", "generation": "g.generation", "lineage": "l.label"}),
    "runs": (
        [("id", "i", 0), ("started_at", "d", 0), ("seed", "i", 0),
         ("generations_target", "i", 1), ("eval_duration", "d", 1),
         ("oyk_version", "s", 1), ("generations", "i", 0), ("genomes", "i", 0)],
        "SELECT r.id, r.started_at, r.seed, s.generations_target, s.eval_duration,"
        " s.oyk_version, (SELECT count(*) FROM generations x WHERE x.run_id = r.id),"
        " (SELECT count(*) FROM genomes y WHERE y.run_id = r.id) FROM runs r LEFT JOIN"
        " run_settings s ON s.run_id = r.id WHERE 1 {where} ORDER BY r.id",
        {"run": "r.id"}),
    "sustain": (
        [("genome_id", "s", 0), ("run_id", "i", 0), ("generation", "i", 0),
         ("lineage", "s", 0), ("fitness", "d", 0), ("duration", "d", 0),
         ("seconds", "d", 0), ("density", "d", 0), ("sustained_distance", "d", 0),
         ("computed_at", "d", 0)],
        "SELECT s.genome_id, g.run_id, g.generation, l.label, g.fitness, s.duration,"
        " s.seconds, s.density, s.distance, s.computed_at FROM sustain s, genomes g,"
        " lineage l WHERE g.id = s.genome_id AND l.genome_id = s.genome_id {where}"
        " ORDER BY s.genome_id",
        {"run": "g.run_id", "generation": "g.generation", "fitness": "g.fitness",
         "lineage": "l.label"}),
}


def expected(db, table, filters=None):
    cols, sql, fcols = TABLES[table]
    where, args = "", []
    for k, v in (filters or {}).items():
        if k in ("generation", "fitness"):
            lo, hi = v
            if lo is not None:
                where += f" AND {fcols[k]} >= ?"
                args.append(lo)
            if hi is not None:
                where += f" AND {fcols[k]} <= ?"
                args.append(hi)
        else:
            where += f" AND {fcols[k]} = ?"
            args.append(v)
    return cols, q(db, sql.format(where=where), *args)


def check_jsonl(name, data, cols, rows):
    lines = data.decode().splitlines()
    eq(f"{name}: rows", len(lines), len(rows))
    bad = []
    for line, row in zip(lines, rows):
        obj = json.loads(line)
        names = [("genome" if t == "j" else c) for c, t, _ in cols]
        if list(obj) != names:
            bad.append(("members", list(obj)))
            break
        for (c, t, _), v in zip(cols, row):
            got = obj["genome" if t == "j" else c]
            if t == "j":
                # the stored text, as it is, is the member's value
                if json.loads(v) != got or v not in line:
                    bad.append((c, "genome differs"))
            elif got != v or type(got) is not type(v) and v is not None:
                bad.append((c, got, v))
        if len(bad) > 3:
            break
    ok(f"{name}: values", not bad, bad)


def check_csv(name, data, cols, rows):
    text = data.decode()
    ok(f"{name}: CRLF line ends", text == "" or text.endswith("\r\n"))
    recs = list(csv.reader(io.StringIO(text, newline="")))
    eq(f"{name}: header", recs[0] if recs else None, [c for c, _, _ in cols])
    eq(f"{name}: rows", len(recs) - 1, len(rows))
    bad = []
    for rec, row in zip(recs[1:], rows):
        for (c, t, _), f, v in zip(cols, rec, row):
            if v is None:
                good = f == ""
            elif t == "i":
                good = int(f) == v
            elif t == "d":
                good = float(f) == v
            else:
                good = f == v
            if not good:
                bad.append((c, f[:60], v if not isinstance(v, str) else v[:60]))
        if len(bad) > 3:
            break
    ok(f"{name}: values", not bad, bad)


READ = """
import { readDuckdb, readHyparquet, metaDuckdb, metaHyparquet } from %s;

const f = process.argv[1];
const big = (k, v) => (typeof v === 'bigint' ? v.toString() : v);
const out = {};
for (const [name, fn, meta] of [['duckdb', readDuckdb, metaDuckdb], ['hyparquet', readHyparquet, metaHyparquet]]) {
  try {
    out[name] = await fn(f);
    const m = await meta(f);
    out[name].metadata = Object.fromEntries(m.keyValue.map(({ key, value }) => [key, value]));
    out[name].numRows = Number(m.numRows);
  } catch (e) { out[name] = { error: String(e && e.stack || e) }; }
}
process.stdout.write(JSON.stringify(out, big));
"""


def parquet_readers(path):
    mod = os.path.join(ROOT, "tests/export/parquet-readers.mjs")
    r = subprocess.run(["node", "--input-type=module", "-e", READ % json.dumps(mod), path],
                       capture_output=True, text=True, cwd=os.path.join(ROOT, "tests"))
    try:
        return json.loads(r.stdout)
    except ValueError:
        return {"duckdb": {"error": r.stderr[-800:]}, "hyparquet": {"error": r.stderr[-800:]}}


def check_parquet(name, path, cols, rows):
    res = parquet_readers(path)
    for reader in ("duckdb", "hyparquet"):
        got = res.get(reader, {})
        if "error" in got:
            ok(f"{name} [{reader}]: read", False, got["error"])
            continue
        names = [c["name"] for c in got["columns"]]
        eq(f"{name} [{reader}]: columns", names, [c for c, _, _ in cols])
        types = [c.get("type") for c in got["columns"]]
        eq(f"{name} [{reader}]: types", types,
           [{"i": "INT64", "d": "DOUBLE"}.get(t, "STRING") for _, t, _ in cols])
        nulls = [bool(c.get("nullable")) for c in got["columns"]]
        eq(f"{name} [{reader}]: nullable", nulls, [bool(n) for _, _, n in cols])
        eq(f"{name} [{reader}]: rows", len(got["rows"]), len(rows))
        bad = []
        for obj, row in zip(got["rows"], rows):
            for (c, t, _), v in zip(cols, row):
                x = obj.get(c)
                if v is None:
                    good = x is None
                elif t == "i":
                    good = x is not None and int(x) == v
                elif t == "d":
                    good = isinstance(x, (int, float)) and float(x) == v
                else:
                    good = x == v
                if not good:
                    bad.append((c, str(x)[:60], str(v)[:60]))
            if len(bad) > 3:
                break
        ok(f"{name} [{reader}]: values", not bad, bad)
        # sums, min, max of the numbers, and the nulls, by column
        for i, (c, t, _) in enumerate(cols):
            if t not in ("i", "d"):
                continue
            want = [r[i] for r in rows if r[i] is not None]
            have = [float(o[c]) for o in got["rows"] if o.get(c) is not None]
            if want:
                ok(f"{name} [{reader}]: {c} sum/min/max",
                   (sum(have), min(have), max(have)) == (float(sum(want)), float(min(want)), float(max(want))),
                   (sum(have), sum(want)))
            eq(f"{name} [{reader}]: {c} nulls", sum(1 for o in got["rows"] if o.get(c) is None),
               sum(1 for r in rows if r[i] is None))
    return res


def main():
    have_readers = os.path.exists(os.path.join(ROOT, "tests/export/parquet-readers.mjs"))
    ok("the Parquet readers are there", have_readers)

    # ---- usage ----
    r = export("--help")
    eq("--help", r.returncode, 0)
    ok("--help usage", r.stdout.startswith(b"usage: oyk-export"))
    ok("--version", export("--version").stdout.startswith(b"oyk-export "))

    db = os.path.join(TMP, "r.db")
    for seed, gens in ((5, 4), (6, 3)):
        r = tool("oyk-evolve", "--db", db, "--generations", str(gens), "--duration", "0.3",
                 "--seed", str(seed), "--jobs", "2", "--quiet")
        eq(f"evolve seed {seed}", r.returncode, 0)
    eq("two runs", q(db, "SELECT count(*) FROM runs")[0][0], 2)
    # the World measures the record's genomes it draws (the sustain table)
    r = tool("oyk-biosphere", "--db", db, "--fast", "--duration", "1", "--residents", "6",
             "--no-frames", "--seed", "3")
    eq("a World on the record", r.returncode, 0)
    ok("the World kept its measures", q(db, "SELECT count(*) FROM sustain")[0][0] > 0)
    nulls = q(db, "SELECT count(*) FROM genomes WHERE parent_id IS NULL")[0][0]
    ok("the record has founders and children", 0 < nulls < q(db, "SELECT count(*) FROM genomes")[0][0])

    # ---- every table x format, whole ----
    for table in TABLES:
        cols, rows = expected(db, table)
        ok(f"{table}: not empty", len(rows) > 0)
        r = export("--db", db, "--table", table)
        eq(f"{table} jsonl: exit", r.returncode, 0)
        check_jsonl(f"{table} jsonl", r.stdout, cols, rows)
        r = export("--db", db, "--table", table, "--format", "csv")
        eq(f"{table} csv: exit", r.returncode, 0)
        check_csv(f"{table} csv", r.stdout, cols, rows)
        out = os.path.join(TMP, f"{table}.parquet")
        r = export("--db", db, "--table", table, "--format", "parquet", "-o", out)
        eq(f"{table} parquet: exit", r.returncode, 0)
        ok(f"{table} parquet: magic", os.path.exists(out) and open(out, "rb").read(4) == b"PAR1")
        if not os.path.exists(out):
            continue
        if have_readers:
            res = check_parquet(f"{table} parquet", out, cols, rows)
            for reader in ("duckdb", "hyparquet"):
                meta = res.get(reader, {}).get("metadata", {})
                eq(f"{table} parquet [{reader}]: metadata table", meta.get("oyk.table"), table)
                eq(f"{table} parquet [{reader}]: metadata version", meta.get("oyk.version"), "0.1.0")
                eq(f"{table} parquet [{reader}]: num_rows", res.get(reader, {}).get("numRows"), len(rows))
                runs = json.loads(meta.get("oyk.runs", "[]"))
                eq(f"{table} parquet [{reader}]: runs and seeds", [(x["id"], x["seed"]) for x in runs], [(1, "5"), (2, "6")])
        # stdout and -o give the same bytes
        r2 = export("--db", db, "--table", table, "--format", "parquet")
        eq(f"{table} parquet: stdout is the file", r2.stdout, open(out, "rb").read())

    # ---- filters ----
    label = q(db, "SELECT label FROM lineage GROUP BY label ORDER BY count(*) DESC LIMIT 1")[0][0]
    # a lineage the World measured, so that its sustain case has rows
    measured = q(db, "SELECT l.label FROM sustain s JOIN lineage l ON l.genome_id = s.genome_id"
                 " LIMIT 1")[0][0]
    cases = [
        ("genomes", ["--run", "2"], {"run": 2}),
        ("genomes", ["--generation", "1:2"], {"generation": (1, 2)}),
        ("genomes", ["--generation", "2:"], {"generation": (2, None)}),
        ("genomes", ["--fitness", "0.05:"], {"fitness": (0.05, None)}),
        ("genomes", ["--fitness", ":0.01"], {"fitness": (None, 0.01)}),
        ("genomes", ["--lineage", label], {"lineage": label}),
        ("genomes", ["--run", "1", "--generation", "0:0", "--fitness", "0:1"],
         {"run": 1, "generation": (0, 0), "fitness": (0, 1)}),
        ("generations", ["--run", "1", "--generation", "1:"], {"run": 1, "generation": (1, None)}),
        ("populations", ["--generation", ":1", "--fitness", "0.01:"], {"generation": (None, 1), "fitness": (0.01, None)}),
        ("lineage", ["--lineage", label, "--run", "1"], {"lineage": label, "run": 1}),
        ("runs", ["--run", "2"], {"run": 2}),
        ("sustain", ["--run", "1", "--fitness", "0.01:"], {"run": 1, "fitness": (0.01, None)}),
        ("sustain", ["--lineage", measured], {"lineage": measured}),
        ("genomes", ["--run", "99"], {"run": 99}),
    ]
    for table, args, f in cases:
        cols, rows = expected(db, table, f)
        r = export("--db", db, "--table", table, *args)
        eq(f"filter {table} {' '.join(args)}: exit", r.returncode, 0)
        check_jsonl(f"filter {table} {' '.join(args)}", r.stdout, cols, rows)
    # nothing matches: still a valid file of each format
    r = export("--db", db, "--table", "genomes", "--format", "csv", "--run", "99")
    eq("empty csv is its header", r.stdout.decode(), ",".join(c for c, _, _ in TABLES["genomes"][0]) + "\r\n")
    out = os.path.join(TMP, "empty.parquet")
    eq("empty parquet", export("--db", db, "--table", "genomes", "--format", "parquet", "--run", "99", "-o", out).returncode, 0)
    if have_readers:
        check_parquet("empty parquet", out, TABLES["genomes"][0], [])

    # ---- bad input: exit 2, a clear message, nothing written ----
    bad = [
        (["--table", "runs", "--fitness", "1:2"], "the runs table has no fitness filter"),
        (["--table", "generations", "--lineage", label], "the generations table has no lineage filter"),
        (["--table", "runs", "--generation", "1:2"], "the runs table has no generation filter"),
        (["--table", "genomes", "--generation", "3:1"], "MIN is above MAX"),
        (["--table", "genomes", "--generation", "1.5:2"], "not a range of whole numbers"),
        (["--table", "genomes", "--fitness", "x"], "not a range MIN:MAX"),
        (["--table", "genomes", "--fitness", "a:b"], "not a range of numbers"),
        (["--table", "genomes", "--fitness", ":"], "an empty range"),
        (["--table", "genomes", "--fitness", "1:2:3"], "not a range MIN:MAX"),
        (["--table", "genomes", "--fitness", "nan:1"], "not a range of numbers"),
        (["--table", "genomes", "--run", "0"], "not a run id"),
        (["--table", "genomes", "--run", "x"], "not a run id"),
        (["--table", "genomes", "--lineage", ""], "empty label"),
        (["--table", "nope"], "no table 'nope'"),
        (["--table", "genomes", "--format", "xml"], "no format 'xml'"),
        ([], "no table"),
        (["--card", "--table", "genomes"], "--card takes no table"),
        (["--card", "--format", "csv"], "--card takes no table, format"),
        (["--table", "genomes", "--run", "99999999999999999999999"], "not a run id"),
        (["--table", "genomes", "--run", " 1"], "not a run id"),
        (["--table", "genomes", "extra"], "unexpected argument 'extra'"),
    ]
    for args, msg in bad:
        out = os.path.join(TMP, "bad.out")
        r = export("--db", db, *args, "-o", out)
        eq(f"bad {' '.join(args)}: exit", r.returncode, 2)
        ok(f"bad {' '.join(args)}: message", msg in r.stderr.decode() and r.stderr.startswith(b"oyk-export: "), r.stderr)
        ok(f"bad {' '.join(args)}: nothing written", not os.path.exists(out))
    r = subprocess.run([os.path.join(BIN, "oyk-export"), "--table", "genomes"], capture_output=True,
                       env={k: v for k, v in os.environ.items() if k != "OYK_DB"})
    eq("no --db", (r.returncode, b"no record" in r.stderr), (2, True))
    r = subprocess.run([os.path.join(BIN, "oyk-export"), "--table", "runs"], capture_output=True,
                       env=dict(os.environ, OYK_DB=db))
    eq("OYK_DB", (r.returncode, len(r.stdout.splitlines())), (0, 2))

    # ---- the record: missing, not ours ----
    r = export("--db", os.path.join(TMP, "none.db"), "--table", "genomes")
    eq("missing record: exit", r.returncode, 1)
    ok("missing record: message", b"none.db" in r.stderr, r.stderr)
    other = os.path.join(TMP, "other.db")
    q(other, "CREATE TABLE t(x)")
    r = export("--db", other, "--table", "genomes")
    eq("not an oyk record", (r.returncode, b"not an oyk database" in r.stderr), (1, True))

    # ---- -o: whole or not at all ----
    out = os.path.join(TMP, "keep.jsonl")
    eq("an older export", export("--db", db, "--table", "generations", "-o", out).returncode, 0)
    with open(out) as f:
        older = f.read()
    r = export("--db", os.path.join(TMP, "none.db"), "--table", "genomes", "-o", out)
    eq("a failed export leaves FILE as it was", open(out).read(), older)
    r = export("--db", db, "--table", "runs", "-o", out)
    eq("a good one replaces it", len(open(out).read().splitlines()), 2)
    ok("no temporary left", [n for n in os.listdir(TMP) if ".tmp-" in n] == [], os.listdir(TMP))
    r = export("--db", db, "--table", "runs", "-o", os.path.join(TMP, "no", "dir", "x"))
    eq("-o in a missing folder", (r.returncode, b"cannot create" in r.stderr), (1, True))
    if os.path.exists("/dev/full"):
        r = export("--db", db, "--table", "genomes", "-o", "/dev/full")
        ok("-o /dev/full fails", r.returncode == 1 and b"cannot write '/dev/full'" in r.stderr, (r.returncode, r.stderr))
        ok("-o a device writes it, never replaces it", stat.S_ISCHR(os.stat("/dev/full").st_mode))
        r = subprocess.run(f"'{BIN}/oyk-export' --db '{db}' --table genomes >/dev/full", shell=True,
                           capture_output=True)
        eq("stdout full", (r.returncode, b"oyk-export: stdout: write error: No space left on device" in r.stderr), (1, True))

    # -o: the mode a new file gets, or the replaced one's; a link's file replaced
    out = os.path.join(TMP, "mode.csv")
    old_mask = os.umask(0o022)
    try:
        export("--db", db, "--table", "runs", "-o", out)
        eq("-o mode of a new file", stat.S_IMODE(os.stat(out).st_mode), 0o644)
        os.chmod(out, 0o640)
        export("--db", db, "--table", "runs", "-o", out)
        eq("-o keeps the mode it replaces", stat.S_IMODE(os.stat(out).st_mode), 0o640)
    finally:
        os.umask(old_mask)
    link = os.path.join(TMP, "link.csv")
    os.symlink(out, link)
    export("--db", db, "--table", "generations", "--format", "csv", "-o", link)
    ok("-o a link: still a link", os.path.islink(link))
    eq("-o a link: its file replaced", len(open(out).read().splitlines()), 1 + len(expected(db, "generations")[1]))
    # a FIFO whose reader leaves early: quiet, exit 0
    fifo = os.path.join(TMP, "fifo")
    os.mkfifo(fifo)
    reader = subprocess.Popen(["head", "-c", "10", fifo], stdout=subprocess.DEVNULL)
    r = export("--db", db, "--table", "genomes", "-o", fifo)
    reader.wait()
    eq("-o a FIFO read in part", (r.returncode, r.stderr), (0, b""))
    # killed while writing: no temporary left behind
    big = os.path.join(TMP, "big.db")
    shutil.copy(db, big)
    c = sqlite3.connect(big)
    for _ in range(6):
        c.execute("INSERT INTO genomes SELECT lower(hex(randomblob(16))), run_id, parent_id, generation,"
                  " fitness, n_segments, n_joints, genome_json, created_at FROM genomes")
    c.execute("INSERT INTO lineage SELECT g.id, g.run_id, g.id, 'x', 0 FROM genomes g WHERE NOT EXISTS"
              " (SELECT 1 FROM lineage l WHERE l.genome_id = g.id)")
    c.commit()
    c.close()
    n_big = q(big, "SELECT count(*) FROM genomes")[0][0]
    for sig in ("TERM", "INT", "HUP"):
        out = os.path.join(TMP, f"killed-{sig}.parquet")
        p = subprocess.Popen([os.path.join(BIN, "oyk-export"), "--db", big, "--table", "genomes",
                              "--format", "parquet", "-o", out], stderr=subprocess.DEVNULL)
        import time
        time.sleep(0.15)
        p.send_signal(getattr(__import__("signal"), "SIG" + sig))
        p.wait()
        left = [n for n in os.listdir(TMP) if n.startswith(f"killed-{sig}")]
        # nothing, or (the export done before the signal came, on a
        # loaded machine: then it dies of the signal after the rename)
        # the whole file in place
        whole = None
        if left == [f"killed-{sig}.parquet"]:
            data = open(out, "rb").read()
            whole = data[:4] == b"PAR1" and data[-4:] == b"PAR1"
            if whole and have_readers:
                whole = parquet_readers(out).get("duckdb", {}).get("numRows") == n_big
        ok(f"SIG{sig} mid-way: nothing left, or the whole export", left == [] or whole, (p.returncode, left, whole))
    # text that is not UTF-8: an error naming the row, in every format
    c = sqlite3.connect(big, isolation_level=None)
    c.execute("UPDATE lineage SET label = CAST(X'302dff41' AS TEXT) WHERE genome_id = "
              "(SELECT id FROM genomes ORDER BY rowid LIMIT 1 OFFSET 3)")
    c.close()
    for fmt in ("jsonl", "csv", "parquet"):
        r = export("--db", big, "--table", "genomes", "--format", fmt, "-o", os.path.join(TMP, "bad." + fmt))
        ok(f"not UTF-8 ({fmt})", r.returncode == 1 and b"row 4 (id " in r.stderr and b"lineage is not UTF-8" in r.stderr
           and not os.path.exists(os.path.join(TMP, "bad." + fmt)), (r.returncode, r.stderr))
    # a record still without tables
    empty = os.path.join(TMP, "empty.db")
    open(empty, "w").close()
    r = export("--db", empty, "--table", "runs")
    eq("no tables yet", (r.returncode, b"no tables yet" in r.stderr and b"empty.db" in r.stderr), (1, True))
    r = export("--db", empty, "--card")
    eq("no tables yet: card", (r.returncode, b"no tables yet" in r.stderr), (1, True))

    # ---- a closed stdout: the reader had what it wanted ----
    r = subprocess.run(f"'{BIN}/oyk-export' --db '{db}' --table genomes | head -n 1", shell=True,
                       capture_output=True)
    eq("closed stdout: one line", len(r.stdout.splitlines()), 1)
    eq("closed stdout: quiet", r.stderr, b"")
    r = subprocess.run(f"'{BIN}/oyk-export' --db '{db}' --table genomes | head -c 10 >/dev/null; "
                       f"echo ${{PIPESTATUS[0]}}", shell=True, capture_output=True, executable="/bin/bash")
    eq("closed stdout: exit", r.stdout.strip(), b"0")

    # ---- while oyk-evolve writes ----
    live = os.path.join(TMP, "live.db")
    eq("a first generation", tool("oyk-evolve", "--db", live, "--generations", "1", "--duration", "0.2",
                                  "--seed", "9", "--quiet").returncode, 0)
    w = subprocess.Popen([os.path.join(BIN, "oyk-evolve"), "--db", live, "--resume", "--generations", "40",
                          "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    grew, consistent = 0, True
    try:
        for i in range(8):
            before = q(live, "SELECT count(*) FROM genomes")[0][0]
            r = export("--db", live, "--table", "genomes")
            after = q(live, "SELECT count(*) FROM genomes")[0][0]
            lines = r.stdout.splitlines()
            ids = [json.loads(x)["id"] for x in lines]
            if r.returncode != 0 or not before <= len(lines) <= after or len(set(ids)) != len(ids):
                consistent = False
                print("  live:", r.returncode, before, len(lines), after, r.stderr[:200])
            grew = max(grew, after - before)
            # a generation's genomes come whole: a multiple of the new ones
            p = export("--db", live, "--table", "populations", "--format", "csv")
            if (len(p.stdout.decode().splitlines()) - 1) % 20:
                consistent = False
                print("  live: populations not whole generations")
    finally:
        w.terminate()
        w.wait()
    ok("exports during evolution are snapshots", consistent)

    # ---- the card ----
    r = export("--db", db, "--card")
    eq("card: exit", r.returncode, 0)
    card = r.stdout.decode()
    n = q(db, "SELECT count(*) FROM genomes")[0][0]
    ok("card: genome count", f"| genomes | {n} |" in card, card[:400])
    ok("card: every table and column", all(f"### {t}" in card and all(f"| {c} |" in card for c, _, _ in TABLES[t][0])
                                          for t in TABLES))
    ok("card: provenance", "| 1 | 5 |" in card and "| 2 | 6 |" in card, card)
    ok("card: how to load", "read_parquet" in card)
    out = os.path.join(TMP, "README.md")
    # the same card, but for the time it was made
    undated = lambda text: re.sub(r"on \d{4}-\d\d-\d\dT[\d:]+Z", "on DATE", text)
    eq("card -o: exit", export("--db", db, "--card", "-o", out).returncode, 0)
    eq("card -o: the card", undated(open(out).read()), undated(card))

    # ---- -o replaces only its own outputs, unless --force ----
    foreign = {
        "README.md": b"# oyk\n\nThe project's README.\n",
        "notes.csv": b"id,name\r\n1,x\r\n",
        "data.jsonl": b'{"id":"x","run_id":1}\n',
        "other.parquet": b"PAR1" + b"\0" * 16 + b"\x10\0\0\0PAR1",
        "card-like.md": b"# oyk dataset\n\nwritten by hand\n",
        "one-line": b"x" * 100,
    }
    for name, content in foreign.items():
        path = os.path.join(TMP, name)
        with open(path, "wb") as f:
            f.write(content)
        for args in (["--card"], ["--table", "runs"], ["--table", "genomes", "--format", "parquet"]):
            r = export("--db", db, *args, "-o", path)
            eq(f"-o foreign {name} {args[-1]}: refused",
               (r.returncode, r.stderr.decode()),
               (1, f"oyk-export: '{path}': exists and is not an oyk-export output "
                   f"(--force replaces it)\n"))
            eq(f"-o foreign {name}: kept", open(path, "rb").read(), content)
        eq(f"-o foreign {name}: nothing beside it",
           [n for n in os.listdir(TMP) if n.startswith(name + ".tmp")], [])
    path = os.path.join(TMP, "README.md")
    eq("--force: exit", export("--db", db, "--card", "-o", path, "--force").returncode, 0)
    eq("--force: the card", undated(open(path).read()), undated(card))
    link = os.path.join(TMP, "link.md")
    os.symlink("notes.csv", link)
    eq("-o a link to a foreign file: refused", export("--db", db, "--card", "-o", link).returncode, 1)
    eq("-o a link: kept", open(os.path.join(TMP, "notes.csv"), "rb").read(), foreign["notes.csv"])
    r = export("--db", db, "--table", "runs", "--force")
    eq("--force without -o", (r.returncode, b"--force is for -o FILE" in r.stderr), (2, True))
    # every output of every table and format is its own to replace, also by another
    own = os.path.join(TMP, "own")
    for table in TABLES:
        for fmt in ("jsonl", "csv", "parquet"):
            eq(f"own {table} {fmt}: first", export("--db", db, "--table", table, "--format", fmt,
                                                   "-o", own).returncode, 0)
            for other in (["--table", table, "--format", fmt], ["--card"], ["--table", "runs"]):
                r = export("--db", db, *other, "-o", own)
                eq(f"own {table} {fmt}: replaced by {' '.join(other)}",
                   (r.returncode, r.stderr), (0, b""))
                eq(f"own {table} {fmt}: back", export("--db", db, "--table", table, "--format", fmt,
                                                      "-o", own).returncode, 0)
    r = export("--db", db, "--table", "trajectories", "--joints", "3", "--format", "csv", "-o", own)
    eq("own trajectories --joints 3: replaced", export("--db", db, "--card", "-o", own).returncode, 0)
    open(own, "w").close()
    eq("an empty file is replaced", export("--db", db, "--table", "runs", "-o", own).returncode, 0)

    # ---- --plot generations: the runs' curves as SVG ----
    import xml.etree.ElementTree as ET
    NS = "{http://www.w3.org/2000/svg}"

    def curves(svg):
        """{(run, kind): [(x, y)]} of the figure's polylines"""
        root = ET.fromstring(svg)
        got = {}
        for pl in root.iter(NS + "polyline"):
            pts = [tuple(map(float, p.split(","))) for p in pl.get("points").split()]
            got[(int(pl.get("data-run")), pl.get("class"))] = pts
        return root, got

    fig = os.path.join(TMP, "runs.svg")
    r = export("--db", db, "--plot", "generations", "-o", fig)
    eq("plot: exit", (r.returncode, r.stderr), (0, b""))
    root, got = curves(open(fig, "rb").read())
    eq("plot: both runs, best, mean and alive", sorted(got),
       [(1, "alive"), (1, "best"), (1, "mean"), (2, "alive"), (2, "best"), (2, "mean")])
    for run in (1, 2):
        rows = q(db, "SELECT generation, best_fitness, mean_fitness FROM generations "
                 "WHERE run_id = ? ORDER BY generation", run)
        eq(f"plot run {run}: a point per generation", len(got[(run, "best")]), len(rows))
        # best above mean everywhere (smaller y), x growing with the generation
        ok(f"plot run {run}: best over mean", all(b[1] <= m[1] + 0.05 for b, m in
                                                 zip(got[(run, "best")], got[(run, "mean")])))
        xs = [p[0] for p in got[(run, "best")]]
        ok(f"plot run {run}: x by generation", xs == sorted(xs) and len(set(xs)) == len(xs))
        # lineages alive: the founders' count, by an independent query
        alive = [n for (n,) in q(db, "SELECT count(DISTINCT l.root_id) FROM populations p JOIN "
                                     "lineage l ON l.genome_id = p.genome_id WHERE p.run_id = ? "
                                     "GROUP BY p.generation ORDER BY p.generation", run)]
        ys = [p[1] for p in got[(run, "alive")]]
        # the same order: more lineages, higher on the chart (smaller y)
        ok(f"plot run {run}: lineages alive", all((a1 > a2) == (y1 < y2) for a1, a2, y1, y2 in
                                                 zip(alive, alive[1:], ys, ys[1:])), (alive, ys))
    text = " ".join(t.text or "" for t in root.iter(NS + "text"))
    ok("plot: the legend names runs and seeds", "run 1 · seed 5" in text and "run 2 · seed 6" in text, text)
    r = export("--db", db, "--plot", "generations", "--run", "2")
    eq("plot --run 2: exit", r.returncode, 0)
    eq("plot --run 2: only run 2", sorted({k[0] for k in curves(r.stdout)[1]}), [2])
    eq("plot: -o again replaces its own", export("--db", db, "--plot", "generations", "-o", fig).returncode, 0)
    for args, says in ((["--plot", "fitness"], b"--plot: no figure 'fitness'"),
                       (["--plot", "generations", "--table", "runs"], b"takes no table"),
                       (["--plot", "generations", "--generation", "1:2"], b"takes no table"),
                       (["--plot", "generations"] + ["--run", "1"] * 5, b"at most 4"),
                       (["--table", "runs", "--run", "1", "--run", "2"], b"--run is given once")):
        r = export("--db", db, *args)
        eq(f"plot {' '.join(args[:4])}: usage", (r.returncode, says in r.stderr), (2, True))
    r = export("--db", db, "--plot", "generations", "--run", "9")
    eq("plot --run 9: no such run", (r.returncode, b"no run 9" in r.stderr), (1, True))
    drawn = os.path.join(TMP, "drawn.svg")  # an SVG somebody else made
    before = b'<?xml version="1.0"?>\n<svg xmlns="http://www.w3.org/2000/svg"/>\n'
    open(drawn, "wb").write(before)
    eq("plot: a foreign SVG is kept", export("--db", db, "--plot", "generations", "-o", drawn).returncode, 1)
    eq("plot: kept", open(drawn, "rb").read(), before)

    print(f"export CLI: {lib.passed} passed, {lib.failed} failed")
    return 0 if lib.failed == 0 else 1


if __name__ == "__main__":
    try:
        rc = main()
    finally:
        shutil.rmtree(TMP, ignore_errors=True)
    sys.exit(rc)
