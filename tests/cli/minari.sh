#!/bin/bash
# CLI tests of oyk-export --format minari: a recorded run exported once per
# joint count and checked by tests/export/minari_check.py (Minari's loading
# rules, and the record), the choice of joint count, an existing dataset,
# damaged blobs (exit 3, the rest written), and the usage errors. OYK_BIN
# points at the binaries.
set -u
: "${OYK_BIN:?set OYK_BIN to the folder of the oyk-* binaries}"
PATH="$OYK_BIN:$PATH"
export PATH
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT INT TERM

. "$(dirname "$0")/lib.sh"
here=$(cd "$(dirname "$0")" && pwd)
# Debian's python3: it has sqlite3, h5py and numpy
py=/usr/bin/python3
q() { $py "$here/sq.py" "$1" "$2"; }
check() { $py "$here/../export/minari_check.py" "$@"; }
# a statement that writes (sq.py opens read-only)
sql() { $py -c 'import sqlite3, sys; c = sqlite3.connect(sys.argv[1]); c.execute(sys.argv[2]); c.commit()' "$1" "$2"; }
empty() { [ -z "$(ls -A "$1" 2>/dev/null)" ]; }

# ---- usage ----
oyk-export --help >"$tmp/out" 2>&1; eq "--help" $? 0
has "--help synopsis" "oyk-export --db PATH --format minari -o DIR [--dataset-id ID]" "$tmp/out"
has "--help --joints" "--joints N" "$tmp/out"
db="$tmp/r.db"
oyk-export --db "$db" --format minari 2>"$tmp/err"; eq "minari without -o" $? 2
has "minari without -o: message" "oyk-export: --format minari needs -o DIR" "$tmp/err"
oyk-export --db "$db" --format minari --table genomes -o "$tmp/o" 2>"$tmp/err"; eq "minari with --table" $? 2
oyk-export --db "$db" --table genomes --dataset-id x-v0 2>"$tmp/err"; eq "--dataset-id without minari" $? 2
oyk-export --db "$db" --table genomes --force 2>"$tmp/err"; eq "--force without minari" $? 2
oyk-export --db "$db" --format minari -o "$tmp/o" --dataset-id ../up-v0 2>"$tmp/err"; eq "bad --dataset-id" $? 2
has "bad --dataset-id: message" "oyk-export: --dataset id: '../up-v0' has an empty or hidden component" "$tmp/err"
oyk-export --db "$db" --format minari -o "$tmp/o" --dataset-id lab 2>"$tmp/err"; eq "--dataset-id without -vN" $? 2
oyk-export --db "$db" --format minari -o "$tmp/o" --joints 9 2>"$tmp/err"; eq "--joints 9" $? 2
has "--joints 9: message" "oyk-export: --joints: '9' is not a joint count (2 to 5)" "$tmp/err"
oyk-export --db "$db" --format minari -o "$tmp/o" --genome xyz 2>"$tmp/err"; eq "--genome xyz" $? 2
oyk-export --db "$db" --format mini -o "$tmp/o" 2>"$tmp/err"; eq "--format mini" $? 2
has "--format mini: message" "(jsonl, csv, parquet, minari, newick)" "$tmp/err"
oyk-export --db "$db" --card --joints 3 2>"$tmp/err"; eq "--card --joints" $? 2
[ ! -e "$tmp/o" ] && ok || bad "a usage error made $tmp/o"

# ---- a record without trajectories ----
oyk-evolve --db "$tmp/plain.db" --seed 3 --generations 1 --duration 1 --quiet >/dev/null
oyk-export --db "$tmp/plain.db" --format minari -o "$tmp/o" >"$tmp/out" 2>"$tmp/err"; eq "no trajectories: exit" $? 1
has "no trajectories: message" "oyk-export: '$tmp/plain.db': no trajectories selected (oyk-evolve --record-trajectories records them)" "$tmp/err"
[ ! -e "$tmp/o" ] && ok || bad "no trajectories: $tmp/o made"

# ---- a recorded run ----
oyk-evolve --db "$db" --seed 3 --generations 2 --duration 2 --record-trajectories --quiet >/dev/null 2>"$tmp/err"
eq "evolve --record-trajectories" $? 0
n_traj=$(q "$db" "SELECT count(*) FROM trajectories")
[ "$n_traj" -gt 0 ] && ok || bad "no trajectories recorded"
joints=$(q "$db" "SELECT DISTINCT n_joints FROM trajectories ORDER BY 1")
n_kinds=$(echo "$joints" | wc -l)
out="$tmp/ds"

# several joint counts: a usage error naming them
if [ "$n_kinds" -gt 1 ]; then
	list=$(echo "$joints" | $py -c 'import sys; j = sys.stdin.read().split(); print(", ".join(j[:-1]) + " and " + j[-1])')
	oyk-export --db "$db" --format minari -o "$out" 2>"$tmp/err"; eq "mixed joints: exit" $? 2
	has "mixed joints: message" "oyk-export: trajectories of $list joints: choose one with --joints" "$tmp/err"
	[ ! -e "$out" ] && ok || bad "mixed joints: $out made"
else
	echo "SKIP: the run has one joint count" >&2
fi

# one dataset per joint count, each as Minari reads it
total=0
for j in $joints; do
	oyk-export --db "$db" --format minari --joints "$j" -o "$out" >"$tmp/out" 2>"$tmp/err"
	eq "joints $j: exit" $? 0
	eq "joints $j: stdout is the path" "$(cat "$tmp/out")" "$out/oykos/lab-j$j-v0"
	eq "joints $j: quiet" "$(cat "$tmp/err")" ""
	check "$out/oykos/lab-j$j-v0" "$db" >"$tmp/chk" 2>&1 && ok || bad "joints $j: $(cat "$tmp/chk")"
	n=$($py -c 'import json, sys; print(json.load(open(sys.argv[1]))["total_episodes"])' "$out/oykos/lab-j$j-v0/data/metadata.json")
	eq "joints $j: episodes" "$n" "$(q "$db" "SELECT count(*) FROM trajectories WHERE n_joints = $j")"
	total=$((total + n))
done
eq "every trajectory in one dataset" "$total" "$n_traj"
eq "nothing else in the namespace" "$(ls -A "$out/oykos" | tr '\n' ' ')" "$(for j in $joints; do printf 'lab-j%s-v0 ' "$j"; done)"
j=$(echo "$joints" | head -1)
ds="$out/oykos/lab-j$j-v0"

# the checker finds what is wrong
cp -r "$ds" "$tmp/bad-v0"
mkdir -p "$tmp/tamper/oykos" && mv "$tmp/bad-v0" "$tmp/tamper/oykos/lab-j$j-v0"
$py -c 'import h5py, sys
with h5py.File(sys.argv[1], "a") as f:
    r = f["episode_0/rewards"]; r[0] = r[0] + 1e-6' "$tmp/tamper/oykos/lab-j$j-v0/data/main_data.hdf5"
check "$tmp/tamper/oykos/lab-j$j-v0" "$db" >"$tmp/chk" 2>&1; eq "checker: a changed reward" $? 1
has "checker: a changed reward: message" "rewards are not the fitness so far's steps" "$tmp/chk"
# an existing dataset is kept, unless --force
touch "$ds/mine"
oyk-export --db "$db" --format minari --joints "$j" -o "$out" >"$tmp/out" 2>"$tmp/err"; eq "existing: exit" $? 1
has "existing: message" "oyk-export: '$ds' exists: --force replaces it" "$tmp/err"
[ -e "$ds/mine" ] && ok || bad "existing: it was touched"
oyk-export --db "$db" --format minari --joints "$j" -o "$out" --force >/dev/null 2>"$tmp/err"; eq "--force: exit" $? 0
[ ! -e "$ds/mine" ] && ok || bad "--force: the old one is still there"
check "$ds" "$db" >"$tmp/chk" 2>&1 && ok || bad "--force: $(cat "$tmp/chk")"
eq "--force: no hidden leftovers" "$(ls -A "$out/oykos" | grep -c '^\.')" 0

# filters and an id of one's own
gid=$(q "$db" "SELECT genome_id FROM trajectories ORDER BY rowid LIMIT 1")
oyk-export --db "$db" --format minari --genome "$gid" --dataset-id one/genome-v3 -o "$out" >"$tmp/out" 2>"$tmp/err"
eq "--genome: exit" $? 0
eq "--genome: path" "$(cat "$tmp/out")" "$out/one/genome-v3"
eq "--genome: one episode" "$($py -c 'import h5py, sys; f = h5py.File(sys.argv[1]); print(len(f), f["episode_0"].attrs["genome_id"])' "$out/one/genome-v3/data/main_data.hdf5")" "1 $gid"
oyk-export --db "$db" --format minari --run 99 -o "$tmp/none" 2>"$tmp/err"; eq "--run 99: exit" $? 1
eq "--run 99: message" "$(head -1 "$tmp/err")" "oyk-export: '$db': no trajectories selected"
[ ! -e "$tmp/none" ] && ok || bad "--run 99: $tmp/none made"
oyk-export --db "$db" --format minari --joints "$j" --generation 1: -o "$tmp/g1" >/dev/null 2>"$tmp/err"
eq "--generation 1:: exit" $? 0
eq "--generation 1:: episodes" "$($py -c 'import h5py, sys; print(len(h5py.File(sys.argv[1])))' "$tmp/g1/oykos/lab-j$j-v0/data/main_data.hdf5")" \
	"$(q "$db" "SELECT count(*) FROM trajectories WHERE n_joints = $j AND generation >= 1")"
# the same filters on a table
eq "--genome on genomes" "$(oyk-export --db "$db" --table genomes --genome "$gid" | wc -l)" 1
eq "--joints on genomes" "$(oyk-export --db "$db" --table genomes --joints "$j" | wc -l)" \
	"$(q "$db" "SELECT count(*) FROM genomes WHERE n_joints = $j")"
oyk-export --db "$db" --table runs --joints "$j" >/dev/null 2>"$tmp/err"; eq "--joints on runs" $? 2

# ---- damaged blobs: left out with a warning, the rest written, exit 3 ----
cp "$db" "$tmp/d.db"
ids=$(q "$tmp/d.db" "SELECT genome_id FROM trajectories WHERE n_joints = $j ORDER BY rowid")
n_j=$(echo "$ids" | wc -l)
first=$(echo "$ids" | head -1)
last=$(echo "$ids" | tail -1)
if [ "$n_j" -ge 2 ]; then
	# another genome's blob: it decodes, but not to its row's hash
	sql "$tmp/d.db" "UPDATE trajectories SET data = (SELECT data FROM trajectories WHERE genome_id = '$last') WHERE genome_id = '$first'"
	oyk-export --db "$tmp/d.db" --format minari --joints "$j" -o "$tmp/dam" >"$tmp/out" 2>"$tmp/err"
	eq "damaged: exit" $? 3
	has "damaged: warning" "oyk-export: '$tmp/d.db': trajectory of $first is damaged (its content does not match its stored sha256): left out" "$tmp/err"
	has "damaged: summary" "1 damaged trajectory left out; $((n_j - 1)) episodes written" "$tmp/err"
	check "$tmp/dam/oykos/lab-j$j-v0" "$tmp/d.db" >"$tmp/chk" 2>&1 && ok || bad "damaged: $(cat "$tmp/chk")"
	eq "damaged: episodes" "$($py -c 'import h5py, sys; print(len(h5py.File(sys.argv[1])))' "$tmp/dam/oykos/lab-j$j-v0/data/main_data.hdf5")" $((n_j - 1))
	# all of the selection damaged: nothing written
	oyk-export --db "$tmp/d.db" --format minari --genome "$first" -o "$tmp/dam2" >"$tmp/out" 2>"$tmp/err"
	eq "all damaged: exit" $? 3
	has "all damaged: message" "every selected trajectory (1) is damaged: no dataset written" "$tmp/err"
	empty "$tmp/dam2" && ok || bad "all damaged: $(find "$tmp/dam2")"
	eq "all damaged: stdout" "$(cat "$tmp/out")" ""
else
	echo "SKIP: one trajectory of $j joints" >&2
fi
# a blob that is not one
sql "$tmp/d.db" "UPDATE trajectories SET data = x'0102' WHERE genome_id = '$last'"
oyk-export --db "$tmp/d.db" --format minari --joints "$j" -o "$tmp/dam3" >/dev/null 2>"$tmp/err"
eq "not a blob: exit" $? 3
has "not a blob: warning" "trajectory of $last is damaged (not a trajectory blob): left out" "$tmp/err"
# ---- a folder that cannot be written ----
touch "$tmp/file"
oyk-export --db "$db" --format minari --joints "$j" -o "$tmp/file" 2>"$tmp/err"; eq "-o a file: exit" $? 1
has "-o a file: message" "oyk-export: '$tmp/file' is not a folder" "$tmp/err"
oyk-export --db "$tmp/missing.db" --format minari -o "$tmp/o" 2>"$tmp/err"; eq "missing record: exit" $? 1
[ ! -e "$tmp/o" ] && ok || bad "missing record: $tmp/o made"

echo "minari: $pass passed, $fail failed"
[ "$fail" -eq 0 ]
