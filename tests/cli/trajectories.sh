#!/bin/sh
# CLI tests of the trajectories: oyk-evolve --record-trajectories, the
# record it makes, oyk-eval --verify on good and damaged records, and the
# trajectories table of oyk-export. OYK_BIN points at the binaries.
set -u
: "${OYK_BIN:?set OYK_BIN to the folder of the oyk-* binaries}"
PATH="$OYK_BIN:$PATH"
export PATH
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT INT TERM

. "$(dirname "$0")/lib.sh"
here=$(cd "$(dirname "$0")" && pwd)
q() { /usr/bin/python3 "$here/sq.py" "$1" "$2"; }

D=2
# everything of a run that must not depend on recording: populations,
# genomes (ids aside), generations
fingerprint() {
	q "$1" "SELECT p.generation, p.slot, p.origin, p.fitness, g.genome_json
	        FROM populations p JOIN genomes g ON g.id = p.genome_id
	        ORDER BY p.generation, p.slot" |
		sed -E 's/"(id|parent_id)":("[0-9a-f]{32}"|null)/"\1":X/g'
	q "$1" "SELECT generation, best_fitness, mean_fitness FROM generations
	        ORDER BY generation"
}

# ---- usage ----
oyk-evolve --help | grep -q -- '--record-trajectories' && ok || bad "--help names --record-trajectories"
oyk-evolve --db "$tmp/u.db" --trajectory-hz 30 2>"$tmp/err"; eq "--trajectory-hz alone" $? 2
has "--trajectory-hz alone message" "--trajectory-hz without --record-trajectories" "$tmp/err"
oyk-evolve --db "$tmp/u.db" --record-trajectories --trajectory-hz 501 2>"$tmp/err"; eq "--trajectory-hz 501" $? 2
oyk-evolve --db "$tmp/u.db" --record-trajectories --trajectory-hz 0 2>"$tmp/err"; eq "--trajectory-hz 0" $? 2
oyk-evolve --db "$tmp/u.db" --record-trajectories --eval-cmd cat 2>"$tmp/err"; eq "with --eval-cmd" $? 2
has "with --eval-cmd message" "recorded by the built-in evaluation" "$tmp/err"
oyk-eval --verify --frames 2>"$tmp/err" </dev/null; eq "--verify --frames" $? 2
oyk-eval --db x.db 2>"$tmp/err" </dev/null; eq "--db without --verify" $? 2
oyk-eval --verify --db "$tmp/u.db" --seed 3 2>"$tmp/err"; eq "--seed without --sample" $? 2
oyk-eval --verify --db "$tmp/u.db" --genome nothex 2>"$tmp/err"; eq "--genome bad id" $? 2
has "--genome bad id message" "is not a genome id" "$tmp/err"
oyk-eval --verify --db "$tmp/missing.db" 2>"$tmp/err"; eq "--verify missing db" $? 1
[ -e "$tmp/u.db" ] && bad "a refused command made the db" || ok

# ---- recording changes nothing of the evolution ----
plain="$tmp/plain.db" rec="$tmp/rec.db"
oyk-evolve --db "$plain" --seed 11 --generations 4 -j 2 --duration $D --quiet >/dev/null; eq "plain run" $? 0
oyk-evolve --db "$rec" --seed 11 --generations 4 -j 2 --duration $D --quiet --record-trajectories >"$tmp/ev"; eq "recorded run" $? 0
fingerprint "$plain" >"$tmp/f1"
fingerprint "$rec" >"$tmp/f2"
cmp -s "$tmp/f1" "$tmp/f2" && ok || bad "recording changed the evolution: $(diff "$tmp/f1" "$tmp/f2" | head -5)"
eq "plain run has no trajectories" "$(q "$plain" 'SELECT count(*) FROM trajectories')" 0

# ---- the record ----
eq "one trajectory per evaluated genome" "$(q "$rec" 'SELECT count(*) FROM genomes g LEFT JOIN trajectories t ON t.genome_id = g.id WHERE t.genome_id IS NULL')" 0
eq "trajectories of 4 generations (20 + 3 x 15)" "$(q "$rec" 'SELECT count(*) FROM trajectories')" 65
eq "stored at 60 Hz" "$(q "$rec" 'SELECT DISTINCT hz FROM trajectories')" 60
eq "joint counts agree" "$(q "$rec" 'SELECT count(*) FROM trajectories t JOIN genomes g ON g.id = t.genome_id WHERE t.n_joints != g.n_joints')" 0
eq "generation is the run's" "$(q "$rec" 'SELECT count(*) FROM trajectories t JOIN lineage l ON l.genome_id = t.genome_id WHERE t.generation != l.born_generation')" 0
eq "last fitness_so_far column is the fitness" "$(q "$rec" 'SELECT count(*) FROM trajectories t JOIN genomes g ON g.id = t.genome_id WHERE t.fitness != g.fitness')" 0
# a creature that stays up has a sample every 1/60 s, the first at t = 0
eq "samples of a full evaluation" "$(q "$rec" 'SELECT max(n_samples) FROM trajectories')" $((D * 60 + 1))
eq "hashes are 64 hex digits" "$(q "$rec" "SELECT count(*) FROM trajectories WHERE length(sha256) != 64 OR sha256 GLOB '*[^0-9a-f]*'")" 0
eq "hashes differ" "$(q "$rec" 'SELECT count(DISTINCT sha256) FROM trajectories')" 65
bytes=$(q "$rec" 'SELECT avg(length(data)) FROM trajectories WHERE n_samples = 121')
awk -v b="$bytes" 'BEGIN { exit !(b > 1000 && b < 121 * 92 * 0.8) }' && ok || bad "blobs are compressed: $bytes bytes for 121 samples"

# the samples themselves, through the export
oyk-export --db "$rec" --table trajectories --format jsonl -o "$tmp/t.jsonl"; eq "export jsonl" $? 0
eq "one row per sample" "$(wc -l <"$tmp/t.jsonl" | tr -d ' ')" "$(q "$rec" 'SELECT sum(n_samples) FROM trajectories')"
# last sample's fitness_so_far, per genome, equals genomes.fitness exactly
jq -r '"\(.genome_id)|\(.fitness_so_far)"' "$tmp/t.jsonl" | awk -F'|' '{ last[$1] = $2 } END { for (g in last) print g "|" last[g] }' | sort >"$tmp/last"
q "$rec" 'SELECT id, fitness FROM genomes ORDER BY id' | /usr/bin/python3 -c '
import sys
for line in sys.stdin:
    i, f = line.strip().split("|")
    print(i + "|" + repr(float(f)))' | sort >"$tmp/fit"
jq -r '"\(.genome_id)|\(.fitness_so_far)"' "$tmp/t.jsonl" | /usr/bin/python3 -c '
import sys
last = {}
for line in sys.stdin:
    i, f = line.strip().split("|")
    last[i] = float(f)
for i in sorted(last):
    print(i + "|" + repr(last[i]))' >"$tmp/last"
cmp -s "$tmp/last" "$tmp/fit" && ok || bad "last fitness_so_far is not the fitness: $(diff "$tmp/last" "$tmp/fit" | head -4)"
eq "steps count from 0, t from 0" "$(jq -c 'select(.step == 0) | [.t, .fitness_so_far]' "$tmp/t.jsonl" | sort -u)" "[0,0]"
eq "t is step / 60 at 60 Hz" "$(jq -r 'select(.step == 60) | .t' "$tmp/t.jsonl" | sort -u)" 1
eq "actions in [-1, 1]" "$(jq -c '[.act_0, .act_1, .act_2, .act_3, .act_4] | map(select(. != null and (. < -1 or . > 1))) | length' "$tmp/t.jsonl" | sort -u)" 0
# (MuJoCo's joint limits are soft: at 100 kg/m3 a gear-8 motor pushes a
# light segment up to about 0.5 rad past the ±1.57 range, never round)
eq "joint angles within the ±1.57 range (and the limit's give)" "$(jq -c '[.obs_0, .obs_1] | map(select(. < -2.4 or . > 2.4)) | length' "$tmp/t.jsonl" | sort -u)" 0
# the start pose: at the origin, upright, at the spawn height
eq "start at the origin, unrotated" "$(jq -c 'select(.step == 0) | [.root_x, .root_y, .root_qw, .root_qx, .root_qy, .root_qz]' "$tmp/t.jsonl" | sort -u)" "[0,0,1,0,0,0]"

# --joints: exactly that creature's columns
nj=$(q "$rec" 'SELECT n_joints FROM trajectories GROUP BY n_joints ORDER BY count(*) DESC LIMIT 1')
oyk-export --db "$rec" --table trajectories --joints "$nj" --format csv -o "$tmp/j.csv"; eq "export --joints" $? 0
want="genome_id,run_id,generation,step,t"
i=0; while [ $i -lt $((nj + 3)) ]; do want="$want,obs_$i"; i=$((i + 1)); done
i=0; while [ $i -lt "$nj" ]; do want="$want,act_$i"; i=$((i + 1)); done
want="$want,fitness_so_far,root_x,root_y,root_z,root_qw,root_qx,root_qy,root_qz"
eq "--joints $nj header" "$(head -1 "$tmp/j.csv" | tr -d '\r')" "$want"
eq "--joints rows" "$(($(wc -l <"$tmp/j.csv") - 1))" "$(q "$rec" "SELECT sum(n_samples) FROM trajectories WHERE n_joints = $nj")"
eq "no empty field with --joints" "$(tail -n +2 "$tmp/j.csv" | grep -c ',,')" 0
g1=$(q "$rec" 'SELECT genome_id FROM trajectories ORDER BY rowid LIMIT 1 OFFSET 7')
oyk-export --db "$rec" --table trajectories --genome "$g1" --format jsonl -o "$tmp/g.jsonl"
eq "--genome rows" "$(wc -l <"$tmp/g.jsonl" | tr -d ' ')" "$(q "$rec" "SELECT n_samples FROM trajectories WHERE genome_id = '$g1'")"
eq "--genome only that genome" "$(jq -r .genome_id "$tmp/g.jsonl" | sort -u)" "$g1"
oyk-export --db "$rec" --table genomes --genome "$g1" --format jsonl | jq -r .id >"$tmp/out"
eq "--genome on genomes" "$(cat "$tmp/out")" "$g1"
oyk-export --db "$rec" --table runs --genome "$g1" -o "$tmp/x" 2>"$tmp/err"; eq "--genome on runs" $? 2
oyk-export --db "$rec" --table trajectories --joints 9 -o "$tmp/x" 2>"$tmp/err"; eq "--joints 9" $? 2
oyk-export --db "$rec" --table trajectories --format parquet -o "$tmp/t.parquet"; eq "export parquet" $? 0
eq "parquet magic" "$(head -c 4 "$tmp/t.parquet")" PAR1
oyk-export --db "$rec" --card -o "$tmp/card.md"; eq "card" $? 0
has "card counts samples" "| trajectories | $(q "$rec" 'SELECT sum(n_samples) FROM trajectories') | sample of a recorded evaluation (65 evaluations" "$tmp/card.md"
has "card lists the columns" "| act_4 | FLOAT, nullable |" "$tmp/card.md"

# ---- verification ----
oyk-eval --verify --db "$rec" -j 2 >"$tmp/v" 2>"$tmp/err"; eq "verify a fresh run" $? 0
eq "one verdict per genome" "$(wc -l <"$tmp/v" | tr -d ' ')" 65
eq "all reproduce" "$(jq -c '[.ok, .fitness_ok, .trajectory.stored_ok, .trajectory.replayed_ok]' "$tmp/v" | sort -u)" "[true,true,true,true]"
has "verify summary" "65 genomes verified (65 with a trajectory): 65 reproduce, 0 do not" "$tmp/err"
eq "verdicts in record order" "$(jq -r .id "$tmp/v")" "$(q "$rec" 'SELECT id FROM genomes ORDER BY rowid')"
oyk-eval --verify --db "$rec" -j 1 >"$tmp/v1" 2>/dev/null
cmp -s "$tmp/v" "$tmp/v1" && ok || bad "verdicts depend on -j"
oyk-eval --verify --db "$plain" --sample 5 --seed 2 >"$tmp/v" 2>"$tmp/err"; eq "verify a sample of an unrecorded run" $? 0
eq "sample size" "$(wc -l <"$tmp/v" | tr -d ' ')" 5
eq "unrecorded: fitness only" "$(jq -c '[.ok, .trajectory]' "$tmp/v" | sort -u)" "[true,null]"
oyk-eval --verify --db "$plain" --sample 5 --seed 2 2>/dev/null | cmp -s - "$tmp/v" && ok || bad "a seed gives the same sample"
oyk-eval --verify --db "$rec" --genome "$g1" >"$tmp/v" 2>/dev/null; eq "verify one genome" $? 0
eq "verify one genome: its verdict" "$(jq -r .id "$tmp/v")" "$g1"
oyk-eval --verify --db "$rec" --genome 0123456789abcdef0123456789abcdef >"$tmp/v" 2>"$tmp/err"; eq "verify an unknown genome" $? 3
has "unknown genome message" "no genome '0123456789abcdef0123456789abcdef'" "$tmp/err"

# damaged records: a flipped byte, a blob swapped without its hash, a blob
# swapped with its hash (intact, but another genome's), a changed fitness
cp "$rec" "$tmp/bad.db"
g2=$(q "$rec" 'SELECT genome_id FROM trajectories ORDER BY rowid LIMIT 1 OFFSET 20')
g3=$(q "$rec" 'SELECT genome_id FROM trajectories ORDER BY rowid LIMIT 1 OFFSET 30')
g4=$(q "$rec" 'SELECT genome_id FROM trajectories ORDER BY rowid LIMIT 1 OFFSET 40')
g5=$(q "$rec" 'SELECT genome_id FROM trajectories ORDER BY rowid LIMIT 1 OFFSET 50')
sqlite3 "$tmp/bad.db" "
UPDATE trajectories SET data = substr(data, 1, 40) || CAST(x'00' AS BLOB) || substr(data, 42) WHERE genome_id = '$g1';
UPDATE trajectories SET data = (SELECT data FROM trajectories WHERE genome_id = '$g3') WHERE genome_id = '$g2';
UPDATE trajectories SET data = (SELECT data FROM trajectories WHERE genome_id = '$g5'),
  sha256 = (SELECT sha256 FROM trajectories WHERE genome_id = '$g5') WHERE genome_id = '$g4';
UPDATE genomes SET fitness = fitness + 0.001 WHERE id = '$g3';"
oyk-eval --verify --db "$tmp/bad.db" >"$tmp/v" 2>"$tmp/err"; eq "verify a damaged record" $? 3
eq "verdicts for all" "$(wc -l <"$tmp/v" | tr -d ' ')" 65
eq "the damaged ones fail" "$(jq -r 'select(.ok | not) | .id' "$tmp/v" | sort)" "$(printf '%s\n' "$g1" "$g2" "$g3" "$g4" | sort)"
eq "flipped byte: stored blob refused" "$(jq -c "select(.id == \"$g1\") | [.trajectory.stored_ok, (.error != null)]" "$tmp/v")" "[false,true]"
eq "swapped blob: hash mismatch" "$(jq -c "select(.id == \"$g2\") | [.fitness_ok, .trajectory.stored_ok, .trajectory.replayed_ok]" "$tmp/v")" "[true,false,true]"
eq "swapped blob and hash: replay differs" "$(jq -c "select(.id == \"$g4\") | [.fitness_ok, .trajectory.stored_ok, .trajectory.replayed_ok]" "$tmp/v")" "[true,true,false]"
eq "changed fitness" "$(jq -c "select(.id == \"$g3\") | [.fitness_ok, .trajectory.replayed_ok]" "$tmp/v")" "[false,true]"
has "damaged summary" "65 genomes verified (65 with a trajectory): 61 reproduce, 4 do not" "$tmp/err"
oyk-export --db "$tmp/bad.db" --table trajectories --genome "$g2" -o "$tmp/x" 2>"$tmp/err"; eq "export a damaged blob" $? 1
has "damaged blob export message" "trajectory of $g2: its content does not match its sha256" "$tmp/err"

# ---- 500 Hz, resume, and a run killed in the middle ----
oyk-evolve --db "$tmp/hz.db" --seed 4 --generations 1 --duration 1 --record-trajectories --trajectory-hz 500 --quiet >/dev/null
eq "500 Hz: a sample per step" "$(q "$tmp/hz.db" 'SELECT DISTINCT hz FROM trajectories'),$(q "$tmp/hz.db" 'SELECT max(n_samples) FROM trajectories')" "500,501"
oyk-evolve --db "$tmp/k.db" --seed 5 --generations 40 -j 2 --duration 3 --record-trajectories --quiet >/dev/null &
pid=$!
sleep 2
kill -9 $pid 2>/dev/null
wait $pid 2>/dev/null
eq "killed: every stored genome has its trajectory" "$(q "$tmp/k.db" 'SELECT count(*) FROM genomes g LEFT JOIN trajectories t ON t.genome_id = g.id WHERE t.genome_id IS NULL')" 0
eq "killed: no trajectory without its genome" "$(q "$tmp/k.db" 'SELECT count(*) FROM trajectories t LEFT JOIN genomes g ON g.id = t.genome_id WHERE g.id IS NULL')" 0
done_gens=$(q "$tmp/k.db" 'SELECT count(*) FROM generations')
oyk-evolve --db "$tmp/k.db" --resume --generations $((done_gens + 2)) --quiet --record-trajectories >/dev/null; eq "resume recording" $? 0
eq "resumed: two more generations" "$(q "$tmp/k.db" 'SELECT count(*) FROM generations')" $((done_gens + 2))
eq "resumed: all recorded" "$(q "$tmp/k.db" 'SELECT count(*) FROM genomes g LEFT JOIN trajectories t ON t.genome_id = g.id WHERE t.genome_id IS NULL')" 0
oyk-eval --verify --db "$tmp/k.db" >/dev/null 2>&1; eq "resumed run verifies" $? 0
eq "integrity" "$(q "$tmp/k.db" 'PRAGMA integrity_check')" ok

echo "trajectories: $pass passed, $fail failed"
[ "$fail" -eq 0 ]
