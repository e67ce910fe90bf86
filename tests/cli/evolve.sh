#!/bin/sh
# CLI tests of oyk-evolve: the record, resume after kill -9, reproducibility
# across -j and --eval-cmd, and the faults. OYK_BIN points at the binaries.
set -u
: "${OYK_BIN:?set OYK_BIN to the folder of the oyk-* binaries}"
PATH="$OYK_BIN:$PATH"
export PATH
tmp=$(mktemp -d)
mnt=""
cleanup() {
	[ -n "$mnt" ] && umount "$mnt" 2>/dev/null
	rm -rf "$tmp"
}
trap cleanup EXIT INT TERM

. "$(dirname "$0")/lib.sh"
here=$(cd "$(dirname "$0")" && pwd)
# exact reals (see sq.py); Debian's python3, which has the sqlite3 module
q() { /usr/bin/python3 "$here/sq.py" "$1" "$2"; }
integrity() { eq "$1: integrity_check" "$(q "$2" 'PRAGMA integrity_check')" ok; }

# Short evaluations keep the suite quick; the rule is the same.
D=1
EVAL="oyk-eval -j 1 --duration $D"

# What must be equal between two runs with the same seed: every population
# slot's origin, fitness, birth and genome (ids aside), and every
# generation's best and mean.
fingerprint() { # DB RUN [GENERATIONS]
	upto=${3:-1000000000}
	q "$1" "SELECT p.generation, p.slot, p.origin, p.fitness,
	        l.born_generation, g.generation, g.genome_json
	        FROM populations p JOIN genomes g ON g.id = p.genome_id
	        JOIN lineage l ON l.genome_id = p.genome_id
	        WHERE p.run_id = $2 AND p.generation < $upto
	        ORDER BY p.generation, p.slot" |
		sed -E 's/"(id|parent_id)":("[0-9a-f]{32}"|null)/"\1":X/g'
	q "$1" "SELECT generation, best_fitness, mean_fitness FROM generations
	        WHERE run_id = $2 AND generation < $upto ORDER BY generation"
}

# ---- usage ----
oyk-evolve --help >"$tmp/out" 2>&1 && ok || bad "--help"
grep -q '^usage: oyk-evolve' "$tmp/out" && ok || bad "--help usage line"
oyk-evolve --version | grep -q '^oyk-evolve [0-9]' && ok || bad "--version"
oyk-evolve --generations 0 2>"$tmp/err"; eq "--generations 0" $? 2
oyk-evolve --resume --seed 1 --db "$tmp/u.db" 2>"$tmp/err"; eq "--resume --seed" $? 2
oyk-evolve --db "$tmp/u.db" --resume 2>"$tmp/err"; eq "resume empty db" $? 1
grep -qF "oyk-evolve: '$tmp/u.db' has no run to resume" "$tmp/err" && ok || bad "resume empty db message: $(cat "$tmp/err")"

# ---- a run and its record ----
db="$tmp/a.db"
oyk-evolve --db "$db" --seed 7 --generations 12 -j 2 --duration $D --quiet >"$tmp/ev" 2>"$tmp/err"
eq "run exit" $? 0
eq "quiet stderr" "$(cat "$tmp/err")" ""
eq "schema version" "$(q "$db" 'PRAGMA user_version')" 8
eq "journal mode" "$(q "$db" 'PRAGMA journal_mode')" wal
# §12, column for column: name, type, not null, primary key
cols() { q "$db" "SELECT group_concat(name || ':' || type || ':' || \"notnull\" || ':' || pk, ' ') FROM pragma_table_info('$1')"; }
eq "runs columns" "$(cols runs)" "id:INTEGER:0:1 started_at:REAL:1:0 seed:INTEGER:1:0"
eq "generations columns" "$(cols generations)" "id:INTEGER:0:1 run_id:INTEGER:1:0 generation:INTEGER:1:0 best_fitness:REAL:1:0 mean_fitness:REAL:1:0 finished_at:REAL:1:0"
eq "genomes columns" "$(cols genomes)" "id:TEXT:0:1 run_id:INTEGER:1:0 parent_id:TEXT:0:0 generation:INTEGER:1:0 fitness:REAL:1:0 n_segments:INTEGER:1:0 n_joints:INTEGER:1:0 genome_json:TEXT:1:0 created_at:REAL:1:0"
eq "runs autoincrement" "$(q "$db" "SELECT count(*) FROM sqlite_master WHERE name = 'runs' AND sql LIKE '%AUTOINCREMENT%'")" 1
eq "genomes foreign key" "$(q "$db" "SELECT \"table\" || '.' || \"to\" FROM pragma_foreign_key_list('genomes')")" runs.id
idx() { q "$db" "SELECT group_concat(name || (CASE WHEN desc THEN ' DESC' ELSE '' END), ',') FROM pragma_index_xinfo('$1') WHERE key"; }
eq "idx_genomes_run_gen" "$(idx idx_genomes_run_gen)" "run_id,generation"
eq "idx_genomes_fitness" "$(idx idx_genomes_fitness)" "run_id,fitness DESC"
eq "populations columns" "$(cols populations)" "run_id:INTEGER:1:1 generation:INTEGER:1:2 slot:INTEGER:1:3 genome_id:TEXT:1:0 fitness:REAL:1:0 origin:TEXT:1:0"
# rows: 20 founders, then 15 new genomes a generation (11 children and 4
# fresh on every 10th); elites are never inserted twice
eq "genome rows" "$(q "$db" 'SELECT count(*) FROM genomes')" $((20 + 15 * 11))
eq "generation rows" "$(q "$db" 'SELECT count(*), min(generation), max(generation) FROM generations')" "12|0|11"
eq "population rows" "$(q "$db" 'SELECT DISTINCT count(*) FROM populations GROUP BY generation')" 20
eq "gen 0 origins" "$(q "$db" "SELECT group_concat(DISTINCT origin) FROM populations WHERE generation = 0")" founder
eq "gen 5 origins" "$(q "$db" "SELECT origin || count(*) FROM populations WHERE generation = 5 GROUP BY origin ORDER BY origin")" "$(printf 'child15\nelite5')"
eq "gen 10 origins" "$(q "$db" "SELECT origin || count(*) FROM populations WHERE generation = 10 GROUP BY origin ORDER BY origin")" "$(printf 'child11\nelite5\nfresh4')"
# elites are last generation's top 5, with their fitness
eq "elites are the top 5" "$(q "$db" "SELECT count(*) FROM populations p JOIN populations q ON q.run_id = p.run_id AND q.generation = p.generation - 1 AND q.genome_id = p.genome_id AND q.slot < 5 AND q.fitness = p.fitness WHERE p.origin = 'elite'")" 55
eq "slots sorted" "$(q "$db" "SELECT count(*) FROM populations p JOIN populations q ON q.run_id = p.run_id AND q.generation = p.generation AND q.slot = p.slot + 1 WHERE q.fitness > p.fitness")" 0
eq "best is slot 0" "$(q "$db" "SELECT count(*) FROM generations g JOIN populations p ON p.run_id = g.run_id AND p.generation = g.generation AND p.slot = 0 WHERE p.fitness != g.best_fitness")" 0
eq "best never decreases" "$(q "$db" "SELECT count(*) FROM generations a JOIN generations b ON b.run_id = a.run_id AND b.generation = a.generation + 1 WHERE b.best_fitness < a.best_fitness")" 0
eq "mean is the mean" "$(q "$db" "SELECT count(*) FROM generations g WHERE abs(g.mean_fitness - (SELECT avg(fitness) FROM populations p WHERE p.run_id = g.run_id AND p.generation = g.generation)) > 1e-12")" 0
eq "children's generation" "$(q "$db" "SELECT count(*) FROM genomes c JOIN genomes p ON p.id = c.parent_id WHERE c.generation != p.generation + 1")" 0
eq "parents exist" "$(q "$db" "SELECT count(*) FROM genomes WHERE parent_id IS NOT NULL AND parent_id NOT IN (SELECT id FROM genomes)")" 0
eq "founders and fresh are roots" "$(q "$db" "SELECT count(*) FROM genomes WHERE parent_id IS NULL")" 24
eq "lineage follows parents" "$(q "$db" "SELECT count(*) FROM lineage c JOIN genomes g ON g.id = c.genome_id JOIN lineage p ON p.genome_id = g.parent_id WHERE c.root_id != p.root_id OR c.label != p.label")" 0
# lineage_best (migration 2) is each lineage's best, the first to reach it
best_by_scan="SELECT l.root_id, l.label, max(g.fitness) FROM lineage l JOIN genomes g ON g.id = l.genome_id GROUP BY l.root_id ORDER BY 1"
eq "lineage_best is the best of each lineage" "$(q "$db" "SELECT root_id, label, fitness FROM lineage_best ORDER BY 1")" "$(q "$db" "$best_by_scan")"
eq "lineage_best holds a genome of its lineage" "$(q "$db" "SELECT count(*) FROM lineage_best b JOIN lineage l ON l.genome_id = b.genome_id JOIN genomes g ON g.id = b.genome_id WHERE l.root_id != b.root_id OR g.fitness != b.fitness")" 0
eq "lineage_best: the first to reach the best" "$(q "$db" "SELECT count(*) FROM lineage_best b JOIN genomes w ON w.id = b.genome_id JOIN lineage l ON l.root_id = b.root_id JOIN genomes g ON g.id = l.genome_id WHERE g.fitness = b.fitness AND g.rowid < w.rowid")" 0
# a schema-1 db (an older oyk's) is upgraded by the writer, backfilled
cp "$db" "$tmp/v1.db"
# (the later migrations' tables go too: what a schema-1 file had not)
later='DROP TABLE trajectories; DROP TABLE embed_sessions; DROP TABLE api_keys; DROP TABLE workspaces; ALTER TABLE run_settings DROP COLUMN density; DROP TABLE sustain;'
sqlite3 "$tmp/v1.db" "DROP TABLE lineage_best; DROP INDEX idx_genomes_fitness_all; DROP INDEX idx_genomes_founders; $later PRAGMA user_version = 1"
oyk-biosphere --db "$tmp/v1.db" --fast --duration 0.1 >/dev/null 2>"$tmp/err"; eq "reader refuses schema 1" $? 1
grep -qF "has schema version 1: run oyk-evolve on it once" "$tmp/err" && ok || bad "schema 1 message: $(cat "$tmp/err")"
oyk-evolve --db "$tmp/v1.db" --resume --generations 12 --quiet >/dev/null 2>"$tmp/err"; eq "upgrade by resume" $? 0
eq "upgraded version" "$(q "$tmp/v1.db" 'PRAGMA user_version')" 8
eq "backfilled lineage_best" "$(q "$tmp/v1.db" "SELECT root_id, label, fitness FROM lineage_best ORDER BY 1")" "$(q "$db" "$best_by_scan")"
# a schema-2 db gains the founders' index
cp "$db" "$tmp/v2.db"
sqlite3 "$tmp/v2.db" "DROP INDEX idx_genomes_founders; $later PRAGMA user_version = 2"
oyk-evolve --db "$tmp/v2.db" --resume --generations 12 --quiet >/dev/null 2>"$tmp/err"; eq "upgrade from schema 2" $? 0
eq "founders' index made" "$(q "$tmp/v2.db" "SELECT count(*) FROM sqlite_master WHERE name = 'idx_genomes_founders'")" 1
eq "fresh labels" "$(q "$db" "SELECT DISTINCT substr(label, 1, 3) FROM lineage WHERE genome_id IN (SELECT genome_id FROM populations WHERE origin = 'fresh')")" "10-"
eq "stored json parses" "$(q "$db" 'SELECT genome_json FROM genomes' | oyk-mutate -n 0 2>&1 | wc -l | tr -d ' ')" 0
# (sqlite3 prints reals with 15 digits: ask for 17, and let jq print both)
eq "stored fitness reproduces" "$(q "$db" "SELECT genome_json FROM genomes ORDER BY id LIMIT 20" | oyk-eval --duration $D | sed -E 's/^\{"id":"([0-9a-f]+)".*"fitness":([^,}]+)\}$/\1|\2/')" \
	"$(q "$db" "SELECT id, fitness FROM genomes ORDER BY id LIMIT 20")"
# events: one line each, the §9 shapes
eq "event count" "$(jq -r .type "$tmp/ev" | sort | uniq -c | awk '{print $2 $1}' | tr '\n' ' ')" \
	"fresh_injection1 generation_complete12 $(jq -r 'select(.type == "new_best") | .type' "$tmp/ev" | sort | uniq -c | awk '{print $2 $1}') run_started1 "
eq "run_started" "$(head -1 "$tmp/ev" | jq -c '[.type, .run_id, .seed, .resumed]')" '["run_started",1,7,false]'
eq "generation_complete shape" "$(grep generation_complete "$tmp/ev" | head -1 | jq -c '[.generation, .population_size, (.best_fitness | type), (.mean_fitness | type)]')" '[0,20,"number","number"]'
eq "generation_complete matches db" "$(grep generation_complete "$tmp/ev" | sed -E 's/.*"generation":([0-9]+),"best_fitness":([^,]+),"mean_fitness":([^,]+),.*/\1|\2|\3/')" \
	"$(q "$db" "SELECT generation, best_fitness, mean_fitness FROM generations ORDER BY generation")"
eq "fresh_injection" "$(grep fresh_injection "$tmp/ev" | jq -c .)" '{"type":"fresh_injection","generation":10,"count":4}'
eq "new_best rises" "$(jq -s '[.[] | select(.type == "new_best") | .fitness] | . == (sort | unique)' "$tmp/ev")" true
eq "new_best lineage" "$(jq -r 'select(.type == "new_best") | .lineage' "$tmp/ev" | grep -cvE '^[0-9]+-[0-9a-f]{8}$')" 0
last_best=$(jq -s -r '[.[] | select(.type == "new_best")] | last | .creature_id' "$tmp/ev")
eq "new_best is the record's best" "$last_best" "$(q "$db" 'SELECT id FROM genomes ORDER BY fitness DESC LIMIT 1')"
integrity "run" "$db"

# ---- the same seed gives the same run, whatever -j or evaluator ----
oyk-evolve --db "$tmp/j1.db" --seed 7 --generations 12 -j 1 --duration $D --quiet >/dev/null
fingerprint "$db" 1 >"$tmp/f_j2"
fingerprint "$tmp/j1.db" 1 >"$tmp/f_j1"
cmp -s "$tmp/f_j1" "$tmp/f_j2" && ok || bad "-j 1 and -j 2 runs differ"
oyk-evolve --db "$tmp/c.db" --seed 7 --generations 12 --duration $D --quiet --eval-cmd "$EVAL" >/dev/null 2>"$tmp/err"
eq "eval-cmd exit" $? 0
fingerprint "$tmp/c.db" 1 >"$tmp/f_c"
cmp -s "$tmp/f_j1" "$tmp/f_c" && ok || bad "--eval-cmd 'oyk-eval' run differs"
oyk-evolve --db "$tmp/p.db" --seed 7 --generations 12 --duration $D --quiet \
	--eval-cmd "parallel --will-cite --pipe -N1 -j 2 $EVAL" >/dev/null 2>"$tmp/err"
eq "parallel exit" $? 0
fingerprint "$tmp/p.db" 1 >"$tmp/f_p"
cmp -s "$tmp/f_j1" "$tmp/f_p" && ok || bad "--eval-cmd through GNU parallel differs"
# the run's duration reaches the evaluator without being repeated
oyk-evolve --db "$tmp/e.db" --seed 7 --generations 3 --duration $D --quiet --eval-cmd "oyk-eval" >/dev/null
fingerprint "$tmp/e.db" 1 | head -60 >"$tmp/f_e"
head -60 "$tmp/f_j1" | cmp -s - "$tmp/f_e" && ok || bad "OYK_EVAL_DURATION did not reach the eval-cmd"
# answers out of order and duplicated (as parallel may do) are fine
oyk-evolve --db "$tmp/s.db" --seed 7 --generations 3 --duration $D --quiet \
	--eval-cmd "$EVAL | tee $tmp/dup | tac; cat $tmp/dup" >/dev/null 2>"$tmp/err"
eq "shuffled and duplicated answers" $? 0
fingerprint "$tmp/s.db" 1 | head -60 >"$tmp/f_s"
head -60 "$tmp/f_j1" | cmp -s - "$tmp/f_s" && ok || bad "shuffled answers changed the run"
# a different seed is a different run
oyk-evolve --db "$tmp/d.db" --seed 8 --generations 2 --duration $D --quiet >/dev/null
fingerprint "$tmp/d.db" 1 | head -20 | cmp -s - "$tmp/f_j1" && bad "seeds 7 and 8 gave the same run" || ok

# ---- resume: --generations counts the run's total ----
oyk-evolve --db "$tmp/r.db" --seed 7 --generations 5 --duration $D --quiet >/dev/null
oyk-evolve --db "$tmp/r.db" --resume --generations 12 --duration $D --quiet >"$tmp/ev2"
eq "resume exit" $? 0
eq "resume event" "$(head -1 "$tmp/ev2" | jq -c '[.run_id, .seed, .resumed, .generation]')" '[1,7,true,5]'
fingerprint "$tmp/r.db" 1 >"$tmp/f_r"
cmp -s "$tmp/f_j1" "$tmp/f_r" && ok || bad "stop at 5 then resume to 12 differs from a straight run"
oyk-evolve --db "$tmp/r.db" --resume=1 --quiet >"$tmp/ev3" 2>"$tmp/err"
eq "resume a finished run" "$(grep -c generation_complete "$tmp/ev3")" 0
oyk-evolve --db "$tmp/r.db" --resume 9 --quiet 2>"$tmp/err"
eq "resume unknown run" $? 1
grep -qF "has no run 9" "$tmp/err" && ok || bad "unknown run message: $(cat "$tmp/err")"
oyk-evolve --db "$tmp/r.db" --resume --duration 2 --generations 13 --quiet 2>"$tmp/err"
eq "resume with another duration" $? 1
eq "a refused resume keeps the target" "$(q "$tmp/r.db" 'SELECT generations_target FROM run_settings')" 12
oyk-evolve --db "$tmp/r.db" --resume --generations 5 --quiet 2>"$tmp/err"
eq "resume below the committed count" $? 1
grep -qF "run 1 already has 12 generations, more than --generations 5" "$tmp/err" && ok || bad "shorter target message: $(cat "$tmp/err")"
eq "a shorter target is not stored" "$(q "$tmp/r.db" 'SELECT generations_target FROM run_settings')" 12

# kill -9 at arbitrary moments, resume each time: the same run
K=30
oyk-evolve --db "$tmp/k0.db" --seed 7 --generations $K -j 2 --duration $D --quiet >/dev/null
fingerprint "$tmp/k0.db" 1 >"$tmp/f_k0"
oyk-evolve --db "$tmp/k.db" --seed 7 --generations $K -j 2 --duration $D --quiet >"$tmp/evk" 2>&1 &
pid=$!
# the run must exist before there is anything to resume
for i in $(seq 200); do grep -q run_started "$tmp/evk" && break; sleep 0.05; done
kills=0
for delay in 0.05 0.3 0.15 0.45 0.2 0.6 0.1 0.35 0.25 0.5; do
	sleep "$delay"
	if kill -9 "$pid" 2>/dev/null; then kills=$((kills + 1)); fi
	wait "$pid" 2>/dev/null
	integrity "after kill -9 #$kills" "$tmp/k.db"
	oyk-evolve --db "$tmp/k.db" --resume --duration $D -j 2 --quiet >/dev/null 2>"$tmp/err" &
	pid=$!
done
wait "$pid"
eq "kill -9 resume exit" $? 0
[ "$kills" -ge 4 ] && ok || bad "only $kills kills landed"
fingerprint "$tmp/k.db" 1 >"$tmp/f_k"
cmp -s "$tmp/f_k0" "$tmp/f_k" && ok || { bad "killed and resumed ($kills kills) differs"; diff "$tmp/f_k0" "$tmp/f_k" | head -5 >&2; }
eq "no duplicate generations" "$(q "$tmp/k.db" 'SELECT count(*) FROM generations')" $K

# SIGTERM stops cleanly after the generation in flight
oyk-evolve --db "$tmp/t.db" --seed 7 --duration $D --quiet >"$tmp/evt" 2>"$tmp/err" &
pid=$!
# once it is evolving (a loaded machine may take a while to get there)
for i in $(seq 100); do grep -q generation_complete "$tmp/evt" && break; sleep 0.1; done
kill -TERM "$pid"
wait "$pid"
eq "SIGTERM exit" $? 0
n=$(q "$tmp/t.db" 'SELECT count(*) FROM generations')
eq "SIGTERM committed what it announced" "$(grep -c generation_complete "$tmp/evt")" "$n"
integrity "after SIGTERM" "$tmp/t.db"
oyk-evolve --db "$tmp/t.db" --resume --generations 12 --duration $D --quiet >/dev/null
fingerprint "$tmp/t.db" 1 >"$tmp/f_t"
cmp -s "$tmp/f_j1" "$tmp/f_t" && ok || bad "SIGTERM then resume differs"

# ^C at a terminal reaches the whole foreground group: the evaluator is
# kept out of it, so the generation in flight still completes
# (a session of its own stands for the terminal's foreground group)
setsid sh -c "echo \$\$ >'$tmp/pgid'; exec oyk-evolve --db '$tmp/i.db' --seed 7 --duration $D --quiet --eval-cmd 'sleep 0.5; $EVAL' >'$tmp/evi' 2>'$tmp/err'" &
for i in $(seq 100); do grep -q generation_complete "$tmp/evi" 2>/dev/null && break; sleep 0.1; done
pg=$(cat "$tmp/pgid")
env kill -INT -- "-$pg"
for i in $(seq 300); do kill -0 "$pg" 2>/dev/null || break; sleep 0.1; done
kill -0 "$pg" 2>/dev/null && bad "^C with eval-cmd: still running" || ok
eq "^C with eval-cmd: no message" "$(cat "$tmp/err")" ""
eq "^C with eval-cmd: committed what it announced" "$(grep -c generation_complete "$tmp/evi")" "$(q "$tmp/i.db" 'SELECT count(*) FROM generations')"
# a second signal abandons it, evaluator and all
oyk-evolve --db "$tmp/i2.db" --seed 7 --duration $D --quiet --eval-cmd "sleep 30.19; $EVAL" >/dev/null 2>"$tmp/err" &
pid=$!
sleep 0.5
kill -TERM "$pid"; sleep 0.2; kill -TERM "$pid"
wait "$pid"
eq "two signals: exit" $? 0
grep -qF "oyk-evolve: stopped: generation 0 abandoned" "$tmp/err" && ok || bad "two signals message: $(cat "$tmp/err")"
eq "two signals: nothing committed" "$(q "$tmp/i2.db" 'SELECT count(*) FROM generations')" 0
pgrep -f "sleep 30.19" >/dev/null && bad "the abandoned evaluator lives on" || ok
integrity "two signals" "$tmp/i2.db"

# ---- faults: clear message, exit 1, nothing half-written ----
fault() { # NAME DB CMD...
	name=$1 fdb=$2
	shift 2
	before=$(q "$fdb" 'SELECT count(*) FROM generations' 2>/dev/null)
	"$@" >/dev/null 2>"$tmp/err"
	eq "$name: exit" $? 1
	eq "$name: one message" "$(grep -c "^oyk-evolve: " "$tmp/err" | tr -d ' ')" "$(grep -c . "$tmp/err" | tr -d ' ')"
	if [ -n "$before" ]; then
		eq "$name: no partial generation" "$(q "$fdb" 'SELECT count(*) FROM generations')" "$before"
		eq "$name: genomes match generations" "$(q "$fdb" 'SELECT count(*) FROM genomes')" \
			"$(q "$fdb" 'SELECT count(*) FROM generations' | awk '{ print $1 ? 20 + 15 * ($1 - 1) : 0 }')"
		integrity "$name" "$fdb"
	fi
}
cp "$tmp/r.db" "$tmp/f.db"
for cmd in "true" "head -c 300" "cat" "head -n 3 | $EVAL" "echo '{\"id\":1,\"fitness\":2}'" \
	"$EVAL | jq -c '.fitness = -1'" "$EVAL | jq -c '.fitness = \"fast\"'" "exit 3"; do
	fault "eval-cmd '$cmd'" "$tmp/f.db" oyk-evolve --db "$tmp/f.db" --resume --generations 20 --duration $D --eval-cmd "$cmd"
	grep -qE "genomes of generation 12 got no valid answer in 3 tries \(([0-9a-f]{32} ?)+\); generation not committed" "$tmp/err" && ok || bad "eval-cmd '$cmd' message: $(tail -1 "$tmp/err")"
done
# a hung evaluator is killed at --eval-timeout and retried --eval-retries
# times; then the run stops naming the genomes, in bounded time
t0=$(date +%s)
fault "hung eval-cmd" "$tmp/f.db" oyk-evolve --db "$tmp/f.db" --resume --generations 20 --duration $D \
	--eval-cmd "sleep 60.23" --eval-timeout 0.5 --eval-retries 1
[ $(($(date +%s) - t0)) -lt 15 ] && ok || bad "hung eval-cmd: not bounded by the timeout"
eq "hung eval-cmd: timeouts" "$(grep -c "^oyk-evolve: eval-cmd 'sleep 60.23' timed out after 0.5 s: killed$" "$tmp/err")" 2
grep -qF "oyk-evolve: eval-cmd: 15 of 15 genomes got no valid answer; asking again (retry 1 of 1)" "$tmp/err" && ok || bad "hung eval-cmd: no retry warning: $(cat "$tmp/err")"
eq "hung eval-cmd: names the 15 genomes" "$(tail -1 "$tmp/err" | grep -oE '[0-9a-f]{32}' | sort -u | wc -l | tr -d ' ')" 15
grep -qF "genomes of generation 12 got no valid answer in 2 tries (" "$tmp/err" && ok || bad "hung eval-cmd message: $(tail -1 "$tmp/err")"
pgrep -x -f "sleep 60.23" >/dev/null && bad "hung eval-cmd: the evaluator lives on" || ok
fault "no retries" "$tmp/f.db" oyk-evolve --db "$tmp/f.db" --resume --generations 20 --duration $D \
	--eval-cmd "exit 0" --eval-retries 0
grep -qF "got no valid answer in 1 try (" "$tmp/err" && ok || bad "--eval-retries 0 message: $(tail -1 "$tmp/err")"
oyk-evolve --eval-timeout 3 2>"$tmp/err"; eq "--eval-timeout without --eval-cmd" $? 2
grep -qF "oyk-evolve: --eval-timeout without --eval-cmd" "$tmp/err" && ok || bad "--eval-timeout without --eval-cmd message: $(cat "$tmp/err")"
oyk-evolve --eval-cmd cat --eval-timeout -1 2>"$tmp/err"; eq "--eval-timeout -1" $? 2
oyk-evolve --eval-cmd cat --eval-retries 101 2>"$tmp/err"; eq "--eval-retries 101" $? 2
grep -qF "oyk-evolve: --eval-retries: 101 is outside [0, 100]" "$tmp/err" && ok || bad "--eval-retries message: $(cat "$tmp/err")"
# every first try hangs after 3 answers; the retry evaluates what it was
# sent and, again, what the first try had (answers for genomes already
# answered, which change nothing): the run is the in-process one
hang="n=\$(cat $tmp/tries 2>/dev/null || echo 0); echo \$((n + 1)) >$tmp/tries; \
if [ \$((n % 2)) = 0 ]; then cat >$tmp/first; $EVAL <$tmp/first | head -n 3; sleep 60; \
else cat $tmp/first - | $EVAL; fi"
oyk-evolve --db "$tmp/hang.db" --seed 7 --generations 2 --duration $D --quiet \
	--eval-cmd "$hang" --eval-timeout 4 >/dev/null 2>"$tmp/err"
eq "hang then retry: exit" $? 0
eq "hang then retry: tries" "$(cat "$tmp/tries")" 4
eq "hang then retry: warnings" "$(grep -c "timed out after 4.0 s: killed" "$tmp/err") $(grep -c "got no valid answer; asking again (retry 1 of 2)" "$tmp/err") $(grep -c . "$tmp/err")" "2 2 4"
fingerprint "$tmp/hang.db" 1 >"$tmp/f_h"
fingerprint "$tmp/j1.db" 1 2 >"$tmp/f_j1_3"
cmp -s "$tmp/f_j1_3" "$tmp/f_h" && ok || bad "hang then retry: the run differs"
# conflicting duplicate answers count as garbled
fault "conflicting answers" "$tmp/f.db" oyk-evolve --db "$tmp/f.db" --resume --generations 20 --duration $D \
	--eval-cmd "$EVAL | tee $tmp/dup; jq -c '.fitness += 1' $tmp/dup"
grep -qF "conflicting answers" "$tmp/err" && ok || bad "conflicting answers not reported"
echo "hello, I am not a database" >"$tmp/text.db"
fault "not sqlite" "$tmp/none" oyk-evolve --db "$tmp/text.db" --generations 1
grep -qF "'$tmp/text.db' is not an oyk database" "$tmp/err" && ok || bad "not sqlite message: $(cat "$tmp/err")"
sqlite3 "$tmp/other.db" "CREATE TABLE notes (t TEXT); INSERT INTO notes VALUES ('mine')"
fault "not ours" "$tmp/none" oyk-evolve --db "$tmp/other.db" --generations 1
grep -qF "'$tmp/other.db' is not an oyk database" "$tmp/err" && ok || bad "not ours message: $(cat "$tmp/err")"
eq "not ours untouched" "$(q "$tmp/other.db" 'SELECT t, (SELECT user_version FROM pragma_user_version) FROM notes')" "mine|0"
cp "$tmp/r.db" "$tmp/new.db"
sqlite3 "$tmp/new.db" 'PRAGMA user_version = 99'
fault "newer schema" "$tmp/new.db" oyk-evolve --db "$tmp/new.db" --resume --generations 20
grep -qF "has schema version 99; this oyk knows up to 8" "$tmp/err" && ok || bad "newer schema message: $(cat "$tmp/err")"
# a second writer is refused while the first runs
oyk-evolve --db "$tmp/l.db" --seed 1 --duration $D --quiet >"$tmp/evl" 2>&1 &
pid=$!
for i in $(seq 100); do grep -q generation_complete "$tmp/evl" && break; sleep 0.1; done
# (the first writer keeps committing meanwhile: no row counts here)
fault "second writer" "$tmp/none" oyk-evolve --db "$tmp/l.db" --seed 2 --generations 1 --duration $D
grep -qF "is in use by another writer" "$tmp/err" && ok || bad "second writer message: $(cat "$tmp/err")"
kill -TERM "$pid"; wait "$pid"
eq "one run only" "$(q "$tmp/l.db" 'SELECT count(*) FROM runs')" 1
eq "an open-ended run has no target" "$(q "$tmp/l.db" 'SELECT generations_target IS NULL FROM run_settings')" 1
integrity "second writer" "$tmp/l.db"
# read-only and full disks, on a small tmpfs of our own
mnt="$tmp/mnt"
mkdir -p "$mnt"
if mount -t tmpfs -o size=600k tmpfs "$mnt" 2>/dev/null; then
	oyk-evolve --db "$mnt/full.db" --seed 3 --duration $D --quiet >/dev/null 2>"$tmp/err"
	eq "full disk: exit" $? 1
	grep -qE "oyk-evolve: cannot (write|migrate) '$mnt/full.db': database or disk is full" "$tmp/err" && ok || bad "full disk message: $(cat "$tmp/err")"
	integrity "full disk" "$mnt/full.db"
	n=$(q "$mnt/full.db" 'SELECT count(*) FROM generations')
	eq "full disk: whole generations" "$(q "$mnt/full.db" 'SELECT count(*) FROM genomes')" $((20 + 15 * (n - 1)))
	[ "$n" -gt 0 ] && ok || bad "full disk: nothing committed"
	cp "$mnt/full.db" "$tmp/moved.db"
	[ -f "$mnt/full.db-wal" ] && cp "$mnt/full.db-wal" "$tmp/moved.db-wal"
	oyk-evolve --db "$tmp/moved.db" --resume --generations $((n + 2)) --quiet >/dev/null 2>"$tmp/err"
	eq "full disk: resume elsewhere" $? 0
	rm -f "$mnt"/*
	oyk-evolve --db "$mnt/ro.db" --seed 3 --generations 2 --duration $D --quiet >/dev/null
	mount -o remount,ro "$mnt"
	fault "read-only disk" "$mnt/ro.db" oyk-evolve --db "$mnt/ro.db" --resume --generations 4 --duration $D
	grep -qF "oyk-evolve: " "$tmp/err" && grep -qiE "read-only|readonly" "$tmp/err" && ok || bad "read-only message: $(cat "$tmp/err")"
	umount "$mnt"
	mnt=""
else
	skip=$((skip + 1))
	echo "SKIP: disk-full and read-only tests need mount -t tmpfs (root)" >&2
fi

# progress: a line per generation on stderr with --progress off a
# terminal, one redrawn line on a terminal, never on stdout
oyk-evolve --db "$tmp/pg.db" --seed 7 --generations 3 --duration $D --progress >"$tmp/out" 2>"$tmp/err"
eq "--progress lines" "$(grep -cE '^run 1  generations [1-3]/3  best [0-9.]+ m  mean [0-9.]+ m  [0-9.]+ evals/s  eta [0-9]+h[0-9]{2}m[0-9]{2}s$' "$tmp/err")" 3
eq "--progress keeps stdout to events" "$(jq -r .type "$tmp/out" | grep -c -v -E '^(run_started|generation_complete|new_best|fresh_injection)$')" 0
oyk-evolve --db "$tmp/pg2.db" --seed 7 --generations 3 --duration $D >"$tmp/out" 2>"$tmp/err"
eq "no progress off a terminal" "$(cat "$tmp/err")" ""
if command -v script >/dev/null 2>&1; then
	script -qec "oyk-evolve --db '$tmp/pg3.db' --seed 7 --generations 3 --duration $D 2>&1 >/dev/null" /dev/null >"$tmp/tty"
	grep -q "$(printf '\r\033\[K')run 1  generations 3/3" "$tmp/tty" && ok || bad "no redrawn progress line on a terminal: $(od -c "$tmp/tty" | head -3)"
	script -qec "oyk-evolve --db '$tmp/pg4.db' --seed 7 --generations 2 --duration $D --quiet 2>&1 >/dev/null" /dev/null >"$tmp/tty"
	eq "--quiet on a terminal" "$(tr -d '\r\n' <"$tmp/tty")" ""
else
	skip=$((skip + 1))
	echo "SKIP: terminal progress needs script(1)" >&2
fi

# a reader that goes away stops the run, committed up to where it went
sh -c "oyk-evolve --db '$tmp/h.db' --seed 7 --generations 12 --duration $D --quiet 2>'$tmp/err'; echo \$? >'$tmp/rc'" | head -1 >/dev/null
eq "closed stdout: exit" "$(cat "$tmp/rc")" 1
grep -qF "oyk-evolve: stdout: write error" "$tmp/err" && ok || bad "closed stdout message: $(cat "$tmp/err")"
[ "$(q "$tmp/h.db" 'SELECT count(*) FROM generations')" -lt 12 ] && ok || bad "closed stdout: the run went on"
integrity "closed stdout" "$tmp/h.db"
# the default folder is made when missing
(cd "$tmp" && oyk-evolve --db sub/new.db --seed 1 --generations 1 --duration $D --quiet >/dev/null)
eq "makes the db folder" "$(q "$tmp/sub/new.db" 'SELECT count(*) FROM generations')" 1
oyk-evolve --db "$tmp/sub/new.db" --resume --quiet >/dev/null 2>"$tmp/err"
grep -qF "run 1 already has its 1 generations" "$tmp/err" && ok || bad "finished run message: $(cat "$tmp/err")"

# ---- physics: the density travels with the run ----
oyk-evolve --db "$tmp/dn.db" --density 5 --generations 1 2>"$tmp/err"; eq "--density 5" $? 2
grep -qF "oyk-evolve: --density: 5.0 is outside [10.0, 10000.0]" "$tmp/err" && ok || bad "--density range message: $(cat "$tmp/err")"
oyk-evolve --db "$tmp/dn.db" --density heavy --generations 1 2>/dev/null; eq "--density heavy" $? 2
oyk-eval --density 20000 <"$here/../fixtures/g4.json" 2>"$tmp/err"; eq "oyk-eval --density 20000" $? 2
grep -qF "oyk-eval: --density: 20000.0 is outside [10.0, 10000.0]" "$tmp/err" && ok || bad "oyk-eval range: $(cat "$tmp/err")"
oyk-mjcf --density 0 <"$here/../fixtures/g4.json" 2>/dev/null; eq "oyk-mjcf --density 0" $? 2
eq "mjcf: every geom at the density" "$(oyk-mjcf --density 250 <"$here/../fixtures/g4.json" | grep -c 'type="box" size="[^"]*" density="250"')" 4
eq "mjcf: the pinned density by default" "$(oyk-mjcf <"$here/../fixtures/g4.json" | grep -c 'density="100"')" 4
eq "mjcf --world: every creature" "$(cat "$here/../fixtures/g4.json" "$here/../fixtures/g4.json" | oyk-mjcf --world --seed 1 --density 300 | grep -c 'density="300"')" 8
# the default is the pinned 100; a run keeps what it was made with
oyk-evolve --db "$tmp/dn.db" --seed 3 --generations 2 --duration $D --quiet >/dev/null; eq "default density run" $? 0
eq "stored default density" "$(q "$tmp/dn.db" 'SELECT density FROM run_settings')" 100.0
oyk-evolve --db "$tmp/dh.db" --seed 3 --generations 2 --duration $D --density 400 --quiet >/dev/null
eq "stored --density" "$(q "$tmp/dh.db" 'SELECT density FROM run_settings')" 400.0
eq "the run evaluated at its density" "$(q "$tmp/dh.db" "SELECT genome_json FROM genomes ORDER BY rowid LIMIT 6" | oyk-eval --duration $D --density 400 | jq -r .fitness)" \
	"$(q "$tmp/dh.db" "SELECT fitness FROM genomes ORDER BY rowid LIMIT 6")"
[ "$(q "$tmp/dn.db" "SELECT group_concat(fitness) FROM (SELECT fitness FROM genomes ORDER BY rowid LIMIT 6)")" != \
  "$(q "$tmp/dh.db" "SELECT group_concat(fitness) FROM (SELECT fitness FROM genomes ORDER BY rowid LIMIT 6)")" ] && ok || bad "density 400 changed nothing"
oyk-evolve --db "$tmp/dh.db" --resume --generations 3 --density 100 --quiet >/dev/null 2>"$tmp/err"; eq "resume with another density" $? 1
grep -qF "oyk-evolve: run 1 was made with --density 400.0, not 100.0: a resumed run keeps its own" "$tmp/err" && ok || bad "density conflict message: $(cat "$tmp/err")"
eq "refused resume wrote nothing" "$(q "$tmp/dh.db" 'SELECT count(*) FROM generations')" 2
oyk-evolve --db "$tmp/dh.db" --resume --generations 3 --density 400 --quiet >/dev/null; eq "resume with its own density" $? 0
oyk-evolve --db "$tmp/dh.db" --resume --generations 4 --quiet >/dev/null; eq "resume keeps it" $? 0
eq "resumed run's fitnesses at 400" "$(q "$tmp/dh.db" "SELECT genome_json FROM genomes WHERE generation >= 2 ORDER BY rowid LIMIT 5" | oyk-eval --duration $D --density 400 | jq -r .fitness)" \
	"$(q "$tmp/dh.db" "SELECT fitness FROM genomes WHERE generation >= 2 ORDER BY rowid LIMIT 5")"
# an eval command gets the run's density, as it gets its duration
oyk-evolve --db "$tmp/de.db" --seed 3 --generations 2 --duration $D --density 400 --eval-cmd 'oyk-eval -j 1' --quiet >/dev/null; eq "eval-cmd run" $? 0
eq "eval-cmd at the run's density" "$(q "$tmp/de.db" "SELECT fitness FROM genomes ORDER BY rowid")" "$(q "$tmp/dh.db" "SELECT fitness FROM genomes ORDER BY rowid LIMIT 35")"
# a record of schema 5 (made before runs stored a density) means 1000:
# it upgrades, and verifies to the bit at MuJoCo's default
oyk-evolve --db "$tmp/v5.db" --seed 4 --generations 2 --duration $D --density 1000 --quiet >/dev/null
sqlite3 "$tmp/v5.db" "ALTER TABLE run_settings DROP COLUMN density; DROP TABLE sustain; PRAGMA user_version = 5"
oyk-eval --verify --db "$tmp/v5.db" >/dev/null 2>"$tmp/err"; eq "reader of schema 5" $? 1
grep -qF "has schema version 5: run oyk-evolve on it once to upgrade it" "$tmp/err" && ok || bad "schema 5 reader message: $(cat "$tmp/err")"
oyk-evolve --db "$tmp/v5.db" --resume --quiet >/dev/null 2>&1
eq "schema 5 upgraded" "$(q "$tmp/v5.db" 'PRAGMA user_version')" 8
eq "no stored density" "$(q "$tmp/v5.db" 'SELECT density IS NULL FROM run_settings')" 1
oyk-eval --verify --db "$tmp/v5.db" >"$tmp/out" 2>"$tmp/err"; eq "schema 5 record verifies" $? 0
eq "schema 5 verdicts" "$(jq -r .ok "$tmp/out" | sort | uniq -c | tr -s ' ')" " 35 true"
oyk-eval --verify --db "$tmp/dh.db" >"$tmp/out" 2>&1; eq "density 400 record verifies" $? 0
oyk-eval --verify --density 100 --db "$tmp/dh.db" 2>"$tmp/err"; eq "--verify --density" $? 2

# ---- the example runs as documented ----
OYK_GENERATIONS=2 OYK_DURATION=$D sh "$here/../../examples/distributed.sh" "$tmp/x.db" >"$tmp/out" 2>"$tmp/err"
eq "examples/distributed.sh" $? 0
eq "examples/distributed.sh output" "$(grep -c '^generation [01]: best' "$tmp/out")" 2
eq "examples/distributed.sh record" "$(q "$tmp/x.db" 'SELECT count(*) FROM genomes')" 35

echo "evolve: $pass passed, $fail failed, $skip skipped"
[ "$fail" -eq 0 ]
