"""tests/web/make_tree.py DB GENERATIONS — add to the real record DB (made
by oyk-evolve, which gives the schema and a genome to copy) one run of
the evolution's shape: 20 founders, then per generation 5 elites kept
and 15 children of the previous population's best, 4 fresh random
genomes every 10 generations; 15 new genomes a generation (7,520 for
500). Prints the run id. The fitnesses are made up; the tree is real in
shape. Its seed is 12749967206335004686, past both 2^53 and 2^63."""
import json, random, sqlite3, sys, uuid
path, gens = sys.argv[1], int(sys.argv[2])
c = sqlite3.connect(path, isolation_level=None)
tmpl = json.loads(c.execute("SELECT genome_json FROM genomes LIMIT 1").fetchone()[0])
rng = random.Random(1)
c.execute("BEGIN")
# a 64-bit seed, as SQLite's signed integer (the page must show all its digits)
SEED = 12749967206335004686
run = c.execute("INSERT INTO runs (started_at, seed) VALUES (0, ?)", (SEED - 2**64,)).lastrowid
def add(parent, gen, born, fit, root):
    gid = uuid.uuid4().hex
    g = dict(tmpl, id=gid, parent_id=parent["id"] if parent else None, generation=gen)
    c.execute("INSERT INTO genomes (id, run_id, parent_id, generation, fitness, n_segments, "
              "n_joints, genome_json, created_at) VALUES (?,?,?,?,?,?,?,?,0)",
              (gid, run, g["parent_id"], gen, fit, len(tmpl["body"]["segments"]),
               len(tmpl["body"]["segments"]) - 1, json.dumps(g)))
    root = root or gid
    c.execute("INSERT INTO lineage (genome_id, run_id, root_id, label, born_generation) "
              "VALUES (?,?,?,?,?)", (gid, run, root, f"0-{root[:8]}", born))
    return {"id": gid, "gen": gen, "fit": fit, "root": root}
pop = [add(None, 0, 0, rng.random() * 0.3, None) for _ in range(20)]
def record(g, members):
    members.sort(key=lambda m: -m[0]["fit"])
    for slot, (m, origin) in enumerate(members):
        c.execute("INSERT INTO populations VALUES (?,?,?,?,?,?)",
                  (run, g, slot, m["id"], m["fit"], origin))
    fits = [m["fit"] for m, _ in members]
    c.execute("INSERT INTO generations (run_id, generation, best_fitness, mean_fitness, "
              "finished_at) VALUES (?,?,?,?,0)", (run, g, max(fits), sum(fits) / len(fits)))
record(0, [(m, "founder") for m in pop])
for g in range(1, gens):
    pop.sort(key=lambda m: -m["fit"])
    elites = pop[:5]
    fresh = 4 if g % 10 == 0 else 0
    kids = []
    for _ in range(15 - fresh):
        p = min(rng.sample(range(len(pop)), 3))
        par = pop[p]
        kids.append(add(par, par["gen"] + 1, g, max(0, par["fit"] + rng.gauss(0.01, 0.05)), par["root"]))
    new = [add(None, 0, g, rng.random() * 0.3, None) for _ in range(fresh)]
    pop = elites + kids + new
    record(g, [(m, "elite") for m in elites] + [(m, "child") for m in kids] +
           [(m, "fresh") for m in new])
c.execute("COMMIT")
print(run)
