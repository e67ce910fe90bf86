"""tests/bench/pages.py PORT DB GENOMES — dataset page latency on one
record, for tests/bench/rest.sh: one keep-alive client asks first pages
(/api/dataset/genomes?limit=100) and deep ones, at 300 cursors spread
evenly over the record's rowids: each page once to warm, then three
rounds of 100 first pages and the 300 deep ones in a shuffled order, one
after another; prints p50/p99 of each kind and of all 1200. Report
only."""
import http.client, random, sqlite3, sys, time

port, db, n = int(sys.argv[1]), sys.argv[2], sys.argv[3]
lo, hi = sqlite3.connect(db).execute("SELECT min(rowid), max(rowid) FROM genomes").fetchone()
c = http.client.HTTPConnection("127.0.0.1", port, timeout=60)


def page(path):
    t = time.perf_counter()
    c.request("GET", path)
    r = c.getresponse()
    body = r.read()
    if r.status != 200 or b'"genomes"' not in body[:200] and b'"rows"' not in body[:200] and not body.startswith(b"{"):
        sys.exit(f"pages: {path}: {r.status} {body[:200]!r}")
    return (time.perf_counter() - t) * 1e3


def q(v, p):
    v = sorted(v)
    return v[min(len(v) - 1, int(len(v) * p))]


deep_paths = [f"/api/dataset/genomes?limit=100&cursor={lo + (hi - lo) * (i + 0.5) / 300:.0f}"
              for i in range(300)]
# warm: the connection, and every page once (the cost of a page, not of
# a cold disk, is what is compared)
for path in ["/api/dataset/genomes?limit=100"] * 20 + deep_paths:
    page(path)
random.seed(1)
first, deep = [], []
for _ in range(3):
    order = deep_paths[:]
    random.shuffle(order)
    first += [page("/api/dataset/genomes?limit=100") for _ in range(100)]
    deep += [page(path) for path in order]
every = first + deep
print(f"  {n:>8} genomes: first p50 {q(first, .5):.2f} p99 {q(first, .99):.2f} ms, "
      f"deep p50 {q(deep, .5):.2f} p99 {q(deep, .99):.2f} ms, all p99 {q(every, .99):.2f} ms")
