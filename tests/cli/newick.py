#!/usr/bin/python3
"""oyk-export --table lineage --format newick, read back by a Newick
parser of its own (not the writer's code): one tree per run, one node per
genome plus the run's root, labels the short ids, branch lengths the
generations between births (lineage.born_generation)."""
import os
import sqlite3
import subprocess
import sys
import tempfile

BIN = os.environ["OYK_BIN"]
fails = 0


def check(name, ok, detail=""):
    global fails
    if not ok:
        fails += 1
        print(f"FAIL: {name} {detail}", file=sys.stderr)


def parse(text):
    """One Newick tree -> list of (label, length, parent index), the root
    first; iterative, so deep trees are fine."""
    nodes = [["", None, -1]]
    stack, cur, i, n = [], 0, 0, len(text)
    assert text[i] == "("
    while i < n:
        c = text[i]
        if c == "(":
            nodes.append(["", None, cur])
            stack.append(cur)
            cur = len(nodes) - 1
            i += 1
        elif c == ",":
            nodes.append(["", None, stack[-1]])
            cur = len(nodes) - 1
            i += 1
        elif c == ")":
            cur = stack.pop()
            i += 1
        elif c == ";":
            break
        else:
            j = i
            while j < n and text[j] not in "(),;:":
                j += 1
            nodes[cur][0] = text[i:j]
            i = j
            if i < n and text[i] == ":":
                j = i + 1
                while j < n and text[j] not in "(),;":
                    j += 1
                nodes[cur][1] = float(text[i + 1:j])
                i = j
    return nodes


with tempfile.TemporaryDirectory() as tmp:
    db = os.path.join(tmp, "t.db")
    for seed, gens in ((1, 13), (2, 4)):
        subprocess.run([f"{BIN}/oyk-evolve", "--db", db, "--seed", str(seed),
                        "--generations", str(gens), "--duration", "0.2",
                        "--quiet"], check=True, stdout=subprocess.DEVNULL)
    out = subprocess.run([f"{BIN}/oyk-export", "--db", db, "--table",
                          "lineage", "--format", "newick"], check=True,
                         capture_output=True, text=True).stdout
    lines = out.splitlines()
    check("one line per run", len(lines) == 2, str(len(lines)))
    con = sqlite3.connect(db)
    for run, line in enumerate(lines, 1):
        check(f"run {run}: ends in its name", line.endswith(f")run_{run};"))
        nodes = parse(line)
        root = 0
        check(f"run {run}: root label", nodes[root][0] == f"run_{run}",
              nodes[root][0])
        body = [x for k, x in enumerate(nodes) if k > root]
        rows = con.execute(
            "SELECT g.id, g.parent_id, l.born_generation FROM genomes g "
            "JOIN lineage l ON l.genome_id = g.id WHERE g.run_id = ?",
            (run,)).fetchall()
        check(f"run {run}: node count", len(body) == len(rows),
              f"{len(body)} vs {len(rows)}")
        born = {r[0][:8]: r[2] for r in rows}
        parent = {r[0][:8]: (r[1] or "")[:8] for r in rows}
        check(f"run {run}: short ids unique", len(born) == len(rows))
        for k, (label, length, p) in enumerate(nodes):
            if k <= root:
                continue
            want_parent = parent.get(label)
            plabel = nodes[p][0]
            if want_parent:
                check(f"run {run}: {label}'s parent", plabel == want_parent,
                      f"{plabel} vs {want_parent}")
                check(f"run {run}: {label}'s branch", length ==
                      born[label] - born[want_parent],
                      f"{length} vs {born[label] - born[want_parent]}")
            else:
                check(f"run {run}: {label} hangs from the root", p == root)
                check(f"run {run}: {label}'s branch", length == born[label])
    # --run: just that tree; a filter newick lacks is a usage error
    one = subprocess.run([f"{BIN}/oyk-export", "--db", db, "--table",
                          "lineage", "--format", "newick", "--run", "2"],
                         capture_output=True, text=True)
    check("--run 2", one.returncode == 0 and one.stdout == lines[1] + "\n")
    for args, want in ((["--table", "genomes"], 2), (["--fitness", "1:"], 2),
                       (["--run", "9"], 1)):
        r = subprocess.run([f"{BIN}/oyk-export", "--db", db, "--format",
                            "newick"] + (["--table", "lineage"]
                                         if "--table" not in args else [])
                           + args, capture_output=True, text=True)
        check(f"newick {args}: exit {want}", r.returncode == want,
              f"{r.returncode} {r.stderr.strip()}")

print(f"newick: {'all passed' if not fails else f'{fails} failed'}")
sys.exit(1 if fails else 0)
