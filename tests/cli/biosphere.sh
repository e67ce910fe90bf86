#!/bin/sh
# CLI tests of oyk-biosphere: the roster and its sources, the §9 shapes,
# the despawn rules provoked on purpose, reproducibility, the clock, the
# control channel, and a db that oyk-evolve is writing at the same time.
# OYK_BIN points at the binaries.
set -u
: "${OYK_BIN:?set OYK_BIN to the folder of the oyk-* binaries}"
PATH="$OYK_BIN:$PATH"
export PATH
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT INT TERM

. "$(dirname "$0")/lib.sh"
in_range() { # NAME VALUE MIN MAX
	if [ "$2" -ge "$3" ] && [ "$2" -le "$4" ]; then ok; else bad "$1: $2 not in [$3, $4]"; fi
}
events() { jq -c "select(.type == \"$1\")" "$2"; }
count() { jq -r "select(.type == \"$1\") | .type" "$2" | wc -l | tr -d ' '; }
frames() { jq -c 'select(has("type") | not)' "$1"; }
BIO="oyk-biosphere --fast --seed 1"

# ---- usage ----
oyk-biosphere --help >"$tmp/out" 2>&1; eq "--help" $? 0
grep -q '^usage: oyk-biosphere' "$tmp/out" && ok || bad "--help usage line"
oyk-biosphere --version | grep -q '^oyk-biosphere [0-9]' && ok || bad "--version"
for a in "--residents 0" "--residents 33" "--residents x" "--duration 0" \
	"--duration -1" "--age-out 0" "--stats-every 0" "--seed z" "--bogus" "extra"; do
	# shellcheck disable=SC2086
	oyk-biosphere --db "$tmp/none.db" $a </dev/null >"$tmp/out" 2>"$tmp/err"
	eq "usage: $a" $? 2
	eq "usage: $a: nothing on stdout" "$(wc -c <"$tmp/out" | tr -d ' ')" 0
done
oyk-biosphere --residents 40 2>"$tmp/err"; has "residents range message" "oyk-biosphere: --residents: 40 is outside [1, 32]" "$tmp/err"

# ---- a missing db: an all-fresh World ----
$BIO --db "$tmp/none.db" --duration 1 </dev/null >"$tmp/w" 2>"$tmp/err"
eq "missing db exit" $? 0
has "missing db note" "oyk-biosphere: '$tmp/none.db' does not exist yet: fresh genomes until it does" "$tmp/err"
[ ! -e "$tmp/none.db" ] && ok || bad "the reader made the db"
eq "initial roster" "$(count resident_spawned "$tmp/w")" 10
eq "all fresh" "$(events resident_spawned "$tmp/w" | jq -r .source | sort -u)" fresh
eq "fresh lineage labels" "$(events resident_spawned "$tmp/w" | jq -r 'select(.lineage != "fresh-" + .creature_id[:8] or .fitness_origin != 0) | .creature_id' | wc -l | tr -d ' ')" 0
eq "slots 0-9" "$(events resident_spawned "$tmp/w" | jq -r .slot | tr '\n' ' ')" "0 1 2 3 4 5 6 7 8 9 "
eq "spawn poses in range" "$(events resident_spawned "$tmp/w" | jq 'select((.pose.x | fabs) > 12 or (.pose.y | fabs) > 12 or .pose.yaw < 0 or .pose.yaw >= 6.283185307179586)' | wc -l | tr -d ' ')" 0
# 60 Hz of sim time: frames at 0, 1/60, ..., 1 s
eq "frame count" "$(frames "$tmp/w" | wc -l | tr -d ' ')" 61
eq "frame times" "$(frames "$tmp/w" | jq -r '.t' | sed -n '1p;2p;61p' | tr '\n' ' ')" "0 0.018 1 "
# the §9 shape, member by member
eq "frame members" "$(frames "$tmp/w" | jq -c 'keys_unsorted' | sort -u)" '["t","uptime","residents"]'
eq "resident members" "$(frames "$tmp/w" | jq -c '.residents[] | keys_unsorted' | sort -u)" '["creature_id","lineage","fitness_origin","age_seconds","bodies"]'
eq "body members" "$(frames "$tmp/w" | jq -c '.residents[].bodies[] | keys_unsorted' | sort -u)" '["id","pos","quat","size"]'
eq "ten residents in every frame" "$(frames "$tmp/w" | jq '.residents | length' | sort -u)" 10
eq "body ids c{idx}_seg_k" "$(frames "$tmp/w" | jq -r '.residents | to_entries[] | .key as $i | .value.bodies | to_entries[] | select(.value.id != "c\($i)_seg_\(.key)") | .value.id' | wc -l | tr -d ' ')" 0
eq "ids are genome ids" "$(frames "$tmp/w" | jq -r '.residents[].creature_id' | grep -cvE '^[0-9a-f]{32}$')" 0
eq "vectors" "$(frames "$tmp/w" | jq -c '.residents[].bodies[] | [(.pos | length), (.quat | length), (.size | length)]' | sort -u)" "[3,4,3]"
# each component to 1e-5 (oyk(7)): the norm within 2·Σ|q|·0.5e-5
eq "unit quaternions" "$(frames "$tmp/w" | jq '.residents[].bodies[].quat | map(. * .) | add | . - 1 | fabs | select(. > 4e-5)' | wc -l | tr -d ' ')" 0
# the raw text (jq would reformat the numbers)
eq "frame precision: pos 4, quat 5, times 4 decimals" "$(grep -v '^{"type"' "$tmp/w" | grep -oE '"(t|uptime|age_seconds)":[^,]*|"(pos|quat)":\[[^]]*' | awk -F'[:,[]' '{ d = ($1 == "\"quat\"") ? 5 : 4; for (i = 2; i <= NF; i++) { if ($i == "") continue; n = split($i, a, "."); if ($i ~ /[eE]/ || (n > 1 && length(a[2]) > d)) bad++ } } END { print bad + 0 }')" 0
eq "ages in sim seconds" "$(frames "$tmp/w" | tail -1 | jq '[.residents[].age_seconds, .uptime] | unique | length')" 1
eq "stats line" "$(count biosphere_stats "$tmp/w")" 1
eq "stats members" "$(events biosphere_stats "$tmp/w" | jq -c keys_unsorted)" '["type","t","uptime","residents_count","spawns_last_hour","despawns_last_hour","despawns_by_reason","mean_resident_age","mean_lifespan"]'
eq "stats counts" "$(events biosphere_stats "$tmp/w" | jq -c '[.residents_count, .spawns_last_hour, .despawns_last_hour]')" "[10,10,0]"

# same seed, same World; another seed, another
$BIO --db "$tmp/none.db" --duration 1 </dev/null 2>/dev/null | cmp -s - "$tmp/w" && ok || bad "--fast --seed not reproducible"
oyk-biosphere --fast --seed 2 --db "$tmp/none.db" --duration 1 </dev/null 2>/dev/null | cmp -s - "$tmp/w" && bad "seeds 1 and 2 gave the same World" || ok

# ---- a record from oyk-evolve ----
db="$tmp/e.db"
oyk-evolve --db "$db" --seed 3 --generations 12 --duration 1 -j 2 --quiet >/dev/null 2>&1
eq "evolve for the record" $? 0
$BIO --db "$db" --duration 2 </dev/null >"$tmp/w" 2>"$tmp/err"
eq "db World exit" $? 0
eq "db World quiet" "$(cat "$tmp/err")" ""
q() { sqlite3 "$db" "$1"; }
# every drawn resident is in the record, with its recorded fitness and label
events resident_spawned "$tmp/w" | jq -r 'select(.source != "fresh") | [.creature_id, .lineage, .source] | @tsv' >"$tmp/drawn"
wrong=0
while IFS="$(printf '\t')" read -r id label src; do
	row=$(q "SELECT l.label FROM genomes g JOIN lineage l ON l.genome_id = g.id WHERE g.id = '$id'")
	[ "$row" = "$label" ] || wrong=$((wrong + 1))
	if [ "$src" = lineage ]; then
		[ "$(q "SELECT genome_id FROM lineage_best WHERE label = '$label'")" = "$id" ] || wrong=$((wrong + 1))
	fi
done <"$tmp/drawn"
eq "drawn residents match the record" $wrong 0
eq "fitness_origin is the recorded fitness" "$(events resident_spawned "$tmp/w" | jq -r 'select(.source == "top_quartile") | "\(.creature_id) \(.fitness_origin)"' | while read -r id f; do q "SELECT abs(fitness - $f) > 1e-12 FROM genomes WHERE id = '$id'"; done | grep -c 1)" 0
eq "lineages of a draw are distinct" "$(events resident_spawned "$tmp/w" | jq -r 'select(.source == "lineage") | .lineage' | sort | uniq -d | wc -l | tr -d ' ')" 0

# the mix over a thousand draws: one resident, replaced every 20 ms
oyk-biosphere --fast --seed 4 --db "$db" --residents 1 --age-out 0.02 --duration 20 --no-frames </dev/null >"$tmp/mix" 2>"$tmp/err"
eq "mix run exit" $? 0
n=$(count resident_spawned "$tmp/mix")
in_range "mix draws" "$n" 1000 1001
# 40/30/30 within 4 standard deviations (15.5, 14.5, 14.5 draws)
in_range "lineage share" "$(events resident_spawned "$tmp/mix" | jq -r .source | grep -c '^lineage$')" 338 462
in_range "top-quartile share" "$(events resident_spawned "$tmp/mix" | jq -r .source | grep -c '^top_quartile$')" 242 358
in_range "fresh share" "$(events resident_spawned "$tmp/mix" | jq -r .source | grep -c '^fresh$')" 242 358
eq "aged out, every one" "$(events resident_despawned "$tmp/mix" | jq -r .reason | sort -u)" aged_out
threshold=$(q "SELECT fitness FROM genomes ORDER BY fitness DESC LIMIT 1 OFFSET (SELECT (count(*) + 3) / 4 - 1 FROM genomes)")
eq "top quartile is the top quartile" "$(events resident_spawned "$tmp/mix" | jq -r "select(.source == \"top_quartile\" and .fitness_origin < $threshold - 1e-12) | .creature_id" | wc -l | tr -d ' ')" 0

# ---- the despawn rules, provoked ----
oyk-random -n 3 --seed 9 >"$tmp/g3"
# beyond 14 m: wandered at the first step
jq -c '. + {pose: {x: 14.5, y: 0, yaw: 0}, lineage: "test-out"}' "$tmp/g3" | head -1 >"$tmp/out.jsonl"
$BIO --db "$tmp/none.db" --residents 2 --roster "$tmp/out.jsonl" --duration 0.1 </dev/null >"$tmp/w" 2>/dev/null
eq "roster exit" $? 0
eq "roster resident first" "$(events resident_spawned "$tmp/w" | head -1 | jq -c '[.source, .lineage, .slot, .pose.x]')" '["roster","test-out",0,14.5]'
eq "wandered" "$(events resident_despawned "$tmp/w" | head -1 | jq -c '[.lineage, .reason, .t]')" '["test-out","wandered",0.002]'
eq "replaced at once" "$(frames "$tmp/w" | sed -n 2p | jq '.residents | length')" 2
eq "sizes are twice the half-extents" "$(frames "$tmp/w" | head -1 | jq -c '.residents[0].bodies | map(.size)')" "$(head -1 "$tmp/g3" | jq -c '.body.segments | map(.size | map(. * 2))')"
# a body that cannot stand: every segment 0.2 m tall and wide, joints still
jq -c '.body.segments |= map(.size[1] = 0.1 | .size[2] = 0.1) | .brain.weights[1] |= map(map(0)) | .brain.biases[1] |= map(0) | . + {pose: {x: 0, y: 0}}' "$tmp/g3" | sed -n 2p >"$tmp/flat.jsonl"
$BIO --db "$tmp/none.db" --residents 1 --roster "$tmp/flat.jsonl" --duration 7 --no-frames </dev/null >"$tmp/w" 2>/dev/null
eq "fell" "$(events resident_despawned "$tmp/w" | head -1 | jq -r .reason)" fell
# it landed within its first second and lay there 5 s
in_range "fell after 5 s below" "$(events resident_despawned "$tmp/w" | head -1 | jq '.age_seconds * 1000 | floor')" 5000 6000
# aged out, with a short --age-out
$BIO --db "$tmp/none.db" --residents 3 --age-out 1.5 --duration 2 --no-frames </dev/null >"$tmp/w" 2>/dev/null
eq "aged_out" "$(events resident_despawned "$tmp/w" | jq -c '[.reason, .age_seconds, .t]' | sort -u)" '["aged_out",1.5,1.5]'
eq "aged out replaced" "$(count resident_spawned "$tmp/w")" 6
$BIO --db "$tmp/none.db" --residents 3 --age-out 1.5 --duration 2 --no-frames --stats-every 1.75 </dev/null >"$tmp/w" 2>/dev/null
eq "stats every 1.75 s" "$(events biosphere_stats "$tmp/w" | jq -c '[.t, .spawns_last_hour, .despawns_last_hour, .despawns_by_reason.aged_out, .mean_lifespan, .mean_resident_age]' | tr '\n' ' ')" \
	"[0,3,0,0,null,0] [1.75,6,3,3,1.5,0.25] "

# ---- a roster with bad records: reported, the rest spawned ----
{
	head -1 "$tmp/g3"
	echo '{"id": 3}'
	head -1 "$tmp/g3" | jq -c '. + {pose: {x: "far"}}'
	head -1 "$tmp/g3" | jq -c '. + {lineage: ""}'
	sed -n 2p "$tmp/g3"
} >"$tmp/mixed.jsonl"
$BIO --db "$tmp/none.db" --residents 3 --roster "$tmp/mixed.jsonl" --duration 0.1 </dev/null >"$tmp/w" 2>"$tmp/err"
eq "bad roster exit" $? 3
has "bad roster: schema" "oyk-biosphere: $tmp/mixed.jsonl:2: " "$tmp/err"
has "bad roster: pose" "oyk-biosphere: $tmp/mixed.jsonl:3: pose.x: not a finite number" "$tmp/err"
has "bad roster: lineage" "oyk-biosphere: $tmp/mixed.jsonl:4: lineage: not a string of 1 to 39 characters" "$tmp/err"
eq "bad roster: good ones spawned" "$(events resident_spawned "$tmp/w" | jq -r .source | tr '\n' ' ')" "roster roster fresh "
head -c 0 /dev/null >"$tmp/empty"
oyk-biosphere --roster "$tmp/nowhere" --db "$tmp/none.db" </dev/null 2>"$tmp/err"; eq "missing roster" $? 1
has "missing roster message" "oyk-biosphere: cannot open '$tmp/nowhere'" "$tmp/err"
oyk-random -n 3 --seed 2 >"$tmp/three"
$BIO --db "$tmp/none.db" --residents 2 --roster "$tmp/three" --duration 0.01 </dev/null >/dev/null 2>"$tmp/err"; eq "roster too long" $? 3
has "roster too long message" "the world is full (2 residents): not spawned" "$tmp/err"

# ---- not a db of ours ----
echo "hello" >"$tmp/junk.db"
oyk-biosphere --db "$tmp/junk.db" --fast --duration 0.1 </dev/null >/dev/null 2>"$tmp/err"; eq "junk db" $? 1
has "junk db message" "oyk-biosphere: '$tmp/junk.db' is not an oyk database" "$tmp/err"

# ---- the control channel ----
printf '%s\n' '{"type":"hello"}' 'nonsense' '' '[1,2]' '{"no":"type"}' '{"type":"later"}' >"$tmp/ctl"
$BIO --db "$tmp/none.db" --duration 0.2 <"$tmp/ctl" >"$tmp/w" 2>"$tmp/err"
eq "control lines: exit" $? 3
has "control: not JSON" "oyk-biosphere: stdin:2: " "$tmp/err"
has "control: not an object" "oyk-biosphere: stdin:4: " "$tmp/err"
has "control: no type" 'oyk-biosphere: stdin:5: no "type" string' "$tmp/err"
eq "control: well-formed lines ignored" "$(grep -c 'stdin:[16]:' "$tmp/err")" 0
eq "control: the World went on" "$(frames "$tmp/w" | wc -l | tr -d ' ')" 13
# an open stdin that says nothing does not hold the physics back
sleep 1 | $BIO --db "$tmp/none.db" --duration 1 >"$tmp/w" 2>/dev/null
eq "silent stdin" "$(frames "$tmp/w" | wc -l | tr -d ' ')" 61

# stdin that never stops (and never ends a line) holds nothing back
timeout 20 $BIO --db "$tmp/none.db" --duration 1 </dev/zero >"$tmp/w" 2>/dev/null
eq "endless stdin: exit" $? 0
eq "endless stdin: frames" "$(frames "$tmp/w" | wc -l | tr -d ' ')" 61
yes '{"type":"noise"}' | timeout 20 $BIO --db "$tmp/none.db" --duration 1 >"$tmp/w" 2>/dev/null
eq "a flood of control lines: frames" "$(frames "$tmp/w" | wc -l | tr -d ' ')" 61

# ---- the clock ----
start=$(date +%s%N)
oyk-biosphere --db "$tmp/none.db" --seed 1 --duration 1.5 </dev/null >"$tmp/w" 2>/dev/null
eq "real time exit" $? 0
took=$((($(date +%s%N) - start) / 1000000))
[ "$took" -ge 1450 ] && ok || bad "real time ran ahead of the wall clock: 1.5 s in $took ms"
eq "real time frames" "$(frames "$tmp/w" | wc -l | tr -d ' ')" 91
# uptime is the wall clock, ages follow it, t is sim time
frames "$tmp/w" | tail -1 | jq -e '.uptime >= 1.45 and .t == 1.5 and (.residents[0].age_seconds - .uptime | fabs) < 0.001' >/dev/null && ok || bad "real-time clocks: $(frames "$tmp/w" | tail -1 | jq -c '[.t, .uptime, .residents[0].age_seconds]')"

# ---- stopping ----
oyk-biosphere --db "$tmp/none.db" --fast </dev/null 2>"$tmp/err" | head -n 3 >"$tmp/w"
eq "closed stdout: lines read" "$(wc -l <"$tmp/w" | tr -d ' ')" 3
eq "closed stdout: quiet" "$(grep -v 'does not exist yet' "$tmp/err")" ""
# closed while an event is written (no frames): still a clean stop
( oyk-biosphere --db "$tmp/none.db" --fast --age-out 0.5 --residents 3 --no-frames </dev/null 2>"$tmp/err"; echo $? >"$tmp/rc" ) | head -n 1 >/dev/null
eq "closed stdout on an event: exit" "$(cat "$tmp/rc")" 0
eq "closed stdout on an event: quiet" "$(grep -v 'does not exist yet' "$tmp/err")" ""
# SIGTERM while blocked writing to a full pipe: a clean stop
mkfifo "$tmp/fifo"
oyk-biosphere --db "$tmp/none.db" --fast </dev/null >"$tmp/fifo" 2>"$tmp/err" &
pid=$!
exec 9<"$tmp/fifo"
sleep 1
kill -TERM $pid
wait $pid
eq "SIGTERM on a full pipe: exit" $? 0
exec 9<&-
eq "SIGTERM on a full pipe: quiet" "$(grep -v 'does not exist yet' "$tmp/err")" ""
oyk-biosphere --db "$tmp/none.db" </dev/null >"$tmp/w" 2>"$tmp/err" &
pid=$!
sleep 1
kill -TERM $pid
wait $pid
eq "SIGTERM exit" $? 0
[ "$(frames "$tmp/w" | wc -l)" -ge 30 ] && ok || bad "SIGTERM: frames before it"
tail -1 "$tmp/w" | jq -e . >/dev/null && ok || bad "SIGTERM: last line cut short"

# ---- the World record (--record) ----
for a in "--record-hz 0" "--record-hz 501" "--record-hz x" "--record ''" "--record-hz 60"; do
	eval "oyk-biosphere --db \"\$tmp/none.db\" $a" </dev/null >"$tmp/out" 2>"$tmp/err"
	eq "usage: $a" $? 2
done
has "record-hz alone" "oyk-biosphere: --record-hz needs --record" "$tmp/err"
rq() { sqlite3 "$tmp/w.rec" "$1"; }
# two residents placed 1 cm into each other (b's root into a's last
# segment), a third drawn; the first three age out at 1.5 s
head -1 "$tmp/g3" >"$tmp/g1"
len=$(jq '.body.segments | map(.size[0] * 2) | add' "$tmp/g1")
{
	jq -c '. + {pose: {x: 0, y: 0, yaw: 0}, lineage: "test-a"}' "$tmp/g1"
	jq -c --argjson x "$len" '.id = "00000000000000000000000000000b0b" | . + {pose: {x: ($x - 0.01), y: 0, yaw: 0}, lineage: "test-b"}' "$tmp/g1"
} >"$tmp/touch.jsonl"
ida=$(jq -r .id "$tmp/g1")
REC="$BIO --db $tmp/none.db --residents 3 --roster $tmp/touch.jsonl --age-out 1.5 --duration 2.5"
$REC --record "$tmp/w.rec" </dev/null >"$tmp/w" 2>"$tmp/err"
eq "record: exit" $? 0
eq "record: quiet" "$(grep -v 'does not exist yet' "$tmp/err")" ""
eq "record: identity" "$(rq 'PRAGMA application_id; PRAGMA user_version; PRAGMA journal_mode' | tr '\n' ' ')" "1870228311 2 wal "
eq "record: session" "$(rq "SELECT json_array(seed, hz, residents, age_out, fast, oyk_version, db_path, ended_at >= started_at) FROM sessions")" "[1,60,3,1.5,1,\"$(oyk-biosphere --version | cut -d' ' -f2)\",\"$tmp/none.db\",1]"
fresh3=$(rq "SELECT substr(creature_id, 1, 8) FROM episodes WHERE life = 3")
eq "record: the first three, aged out" "$(rq "SELECT group_concat(json_array(life, source, lineage, spawned_t, ended_t, end_reason, n_samples), ' ') FROM (SELECT * FROM episodes WHERE life <= 3 ORDER BY life)")" \
	"[1,\"roster\",\"test-a\",0.0,1.5,\"aged_out\",91] [2,\"roster\",\"test-b\",0.0,1.5,\"aged_out\",91] [3,\"fresh\",\"fresh-$fresh3\",0.0,1.5,\"aged_out\",91]"
eq "record: the newcomers, stopped" "$(rq "SELECT group_concat(json_array(life, spawned_t, ended_t, end_reason, n_samples), ' ') FROM (SELECT * FROM episodes WHERE life >= 4 ORDER BY life)")" \
	'[4,1.5,2.5,"stopped",61] [5,1.5,2.5,"stopped",61] [6,1.5,2.5,"stopped",61]'
eq "record: samples = life x hz + 1" "$(rq "SELECT count(*) FROM episodes WHERE n_samples != CAST(round((ended_t - spawned_t) * hz) AS INTEGER) + 1")" 0
eq "record: creatures" "$(rq "SELECT creature_id = genome_id AND creature_id = json_extract(genome_json, '\$.id') FROM episodes WHERE life = 1")$(rq "SELECT creature_id FROM episodes WHERE life = 1")" "1$ida"
eq "record: blobs and hashes" "$(rq "SELECT count(*) FROM episodes WHERE hex(substr(data, 1, 4)) = '4F594B54' AND length(sha256) = 64 AND hz = 60 AND n_joints = json_array_length(genome_json, '\$.body.segments') - 1")" 6
eq "record: distance and fitness" "$(rq "SELECT count(*) FROM episodes WHERE distance >= 0 AND fitness >= 0 AND fitness <= distance + 1e-9 AND spawned_at <= ended_at")" 6
# the roster pair touched from the first step: one contact, both states
eq "record: first contact" "$(rq "SELECT json_array(t, a_life, b_life, a_creature, b_creature) FROM contacts ORDER BY t LIMIT 1")" "[0.002,1,2,\"$ida\",\"00000000000000000000000000000b0b\"]"
nj=$(jq '.body.segments | length - 1' "$tmp/g1")
eq "record: both states" "$(rq "SELECT json_array(json_array_length(a_state, '\$.pose'), json_array_length(a_state, '\$.linvel'), json_array_length(a_state, '\$.joints'), json_array_length(b_state, '\$.pose'), json_array_length(b_state, '\$.linvel'), json_array_length(b_state, '\$.joints')) FROM contacts ORDER BY t LIMIT 1")" "[7,3,$nj,7,3,$nj]"
eq "record: states where they were" "$(rq "SELECT abs(json_extract(b_state, '\$.pose[0]') - json_extract(a_state, '\$.pose[0]') - ($len - 0.01)) < 0.01 FROM contacts ORDER BY t LIMIT 1")" 1
eq "record: one row per onset" "$(rq "SELECT count(*) FROM contacts c JOIN contacts d ON d.session_id = c.session_id AND d.a_life = c.a_life AND d.b_life = c.b_life AND d.t > c.t AND d.t < c.t + 0.0039")" 0
eq "record: contacts of lives" "$(rq "SELECT count(*) FROM contacts c LEFT JOIN episodes e ON e.session_id = c.session_id AND e.life = c.a_life WHERE e.id IS NULL OR c.a_life >= c.b_life")" 0
# the same World with frames, recorded or not, and at 500 Hz
$REC </dev/null >"$tmp/w0" 2>/dev/null
$REC --record "$tmp/w500.rec" --record-hz 500 </dev/null >"$tmp/w1" 2>/dev/null
cmp -s "$tmp/w0" "$tmp/w1" && ok || bad "--record changed the World"
cmp -s "$tmp/w0" "$tmp/w" && ok || bad "--record changed the World (60 Hz)"
eq "record at 500 Hz" "$(sqlite3 "$tmp/w500.rec" "SELECT group_concat(DISTINCT n_samples) FROM episodes")" "751,501"
# a second session in the same file
$BIO --db "$tmp/none.db" --residents 2 --duration 0.5 --no-frames --record "$tmp/w.rec" </dev/null >/dev/null 2>&1
eq "record: second session" "$(rq "SELECT group_concat(s, ' ') FROM (SELECT session_id || ':' || count(*) AS s FROM episodes GROUP BY session_id ORDER BY session_id)")" "1:6 2:2"
# SIGTERM in real time: every resident written, as stopped
oyk-biosphere --db "$tmp/none.db" --record "$tmp/term.rec" </dev/null >/dev/null 2>"$tmp/err" &
pid=$!
sleep 1.5
kill -TERM $pid
wait $pid
eq "record on SIGTERM: exit" $? 0
eq "record on SIGTERM: all stopped" "$(sqlite3 "$tmp/term.rec" "SELECT count(*) || ' ' || group_concat(DISTINCT end_reason) FROM episodes")" "10 stopped"
eq "record on SIGTERM: samples" "$(sqlite3 "$tmp/term.rec" "SELECT count(*) FROM episodes WHERE ended_t < 1 OR n_samples != CAST(round(ended_t * 60) AS INTEGER) + 1")" 0
eq "record on SIGTERM: session ended" "$(sqlite3 "$tmp/term.rec" "SELECT count(ended_at) FROM sessions")" 1
# SIGTERM while blocked writing to a full pipe: they are written too
mkfifo "$tmp/fifo2"
oyk-biosphere --db "$tmp/none.db" --fast --record "$tmp/fifo.rec" </dev/null >"$tmp/fifo2" 2>"$tmp/err" &
pid=$!
exec 9<"$tmp/fifo2"
sleep 1
kill -TERM $pid
wait $pid
eq "record, SIGTERM on a full pipe: exit" $? 0
exec 9<&-
eq "record, SIGTERM on a full pipe: written" "$(sqlite3 "$tmp/fifo.rec" "SELECT count(*) || ' ' || group_concat(DISTINCT end_reason) FROM episodes")" "10 stopped"
# not a World record: the Lab's db, or not SQLite
oyk-biosphere --db "$db" --fast --duration 0.1 --record "$db" </dev/null >"$tmp/out" 2>"$tmp/err"
eq "the db as its own record: exit" $? 2
has "the db as its own record: message" "oyk-biosphere: --record: the World's record cannot be the database it draws from" "$tmp/err"
oyk-biosphere --db "$tmp/none.db" --fast --duration 0.1 --record "$db" </dev/null >"$tmp/out" 2>"$tmp/err"
eq "Lab db as a record: exit" $? 1
has "Lab db as a record: message" "oyk-biosphere: '$db' is an oyk database (the Lab's record), not a World record" "$tmp/err"
eq "Lab db as a record: nothing on stdout" "$(wc -c <"$tmp/out" | tr -d ' ')" 0
eq "Lab db left alone" "$(q "SELECT count(*) FROM sqlite_master WHERE name IN ('sessions', 'episodes', 'contacts')")" 0
oyk-biosphere --db "$tmp/none.db" --fast --duration 0.1 --record "$tmp/junk.db" </dev/null >/dev/null 2>"$tmp/err"
eq "junk record: exit" $? 1
has "junk record: message" "oyk-biosphere: '$tmp/junk.db' is not a World record (not SQLite)" "$tmp/err"
# a record that cannot be written (a file-size limit): said once, the
# World goes on to its end, exit 1
( ulimit -f 100; oyk-biosphere --db "$tmp/none.db" --fast --seed 1 --age-out 2 --duration 30 --no-frames --record-hz 500 --record "$tmp/full.rec" </dev/null 2>"$tmp/err"; echo $? >"$tmp/rc" ) | cat >"$tmp/w"
eq "full record: exit" "$(cat "$tmp/rc")" 1
eq "full record: said once" "$(grep -c 'recording stopped' "$tmp/err")" 1
has "full record: message" "oyk-biosphere: cannot write '$tmp/full.rec': " "$tmp/err"
eq "full record: the World went on" "$(events biosphere_stats "$tmp/w" | tail -1 | jq .t)" 30
# removed while recording
oyk-biosphere --db "$tmp/none.db" --seed 1 --residents 3 --age-out 1 --duration 1.5 --no-frames --record "$tmp/gone.rec" </dev/null >"$tmp/w" 2>"$tmp/err" &
pid=$!
sleep 0.5
rm -f "$tmp/gone.rec" "$tmp/gone.rec-wal" "$tmp/gone.rec-shm"
wait $pid
eq "removed record: exit" $? 1
has "removed record: message" "oyk-biosphere: cannot write '$tmp/gone.rec': it was removed or replaced: recording stopped, the World goes on" "$tmp/err"
eq "removed record: the World went on" "$(count resident_despawned "$tmp/w")" 3

# ---- a db that oyk-evolve is writing ----
live="$tmp/live.db"
oyk-evolve --db "$live" --seed 5 --generations 40 --duration 1 -j 1 --quiet >/dev/null 2>"$tmp/everr" &
evolve=$!
# (the plain draw: a World that measures each new candidate, in batch
# time, would spend its minutes on the measures; one that does follows)
oyk-biosphere --db "$live" --fast --seed 6 --residents 4 --age-out 0.5 --duration 300 --no-frames --no-sustain-filter </dev/null >"$tmp/w" 2>"$tmp/err"
eq "World beside evolve: exit" $? 0
oyk-biosphere --db "$live" --fast --seed 7 --residents 4 --age-out 5 --duration 30 --no-frames </dev/null >"$tmp/w2" 2>>"$tmp/err"
eq "measuring World beside evolve: exit" $? 0
[ "$(sqlite3 "$live" 'SELECT count(*) FROM sustain')" -gt 0 ] && ok || bad "no measure kept beside the evolution: $(cat "$tmp/err")"
wait $evolve
eq "evolve beside the World: exit" $? 0
eq "no lock trouble" "$(grep -c -i 'locked\|busy' "$tmp/err")" 0
[ "$(events resident_spawned "$tmp/w" | jq -r .source | grep -c -v fresh)" -gt 0 ] && ok || bad "World beside evolve drew nothing from the record"
eq "evolve finished its run" "$(sqlite3 "$live" 'SELECT count(*) FROM generations')" 40
eq "evolve's record intact" "$(sqlite3 "$live" 'PRAGMA integrity_check')" ok

# ---- bodies for outside agents: the control channel ----
oyk-random -n 2 --seed 4 >"$tmp/agents"
g1=$(sed -n 1p "$tmp/agents")
nj1=$(($(echo "$g1" | jq '.body.segments | length') - 1))
acts=$(jq -nc --argjson n "$nj1" '[range($n)] | map(1)')
# in real time, the lines a moment apart, as oyk-serve writes them
{
	echo "{\"type\":\"embody\",\"slot\":\"e1\",\"name\":\"walker\",\"lineage\":\"0-test\",\"step_hz\":20,\"genome\":$g1}"
	echo '{"type":"act","slot":"e9","action":[1,1]}'
	sleep 0.3
	for i in 1 2 3; do echo "{\"type\":\"act\",\"slot\":\"e1\",\"action\":$acts}"; sleep 0.05; done
	echo "{\"type\":\"embody\",\"slot\":\"e1\",\"genome\":$g1}"
	echo '{"type":"embody","slot":"e2","genome":{"id":"nope"}}'
	echo "{\"type\":\"embody\",\"slot\":\"e\\\"4\",\"genome\":$g1}"
	echo "{\"type\":\"embody\",\"slot\":\"e3\",\"pose\":{\"x\":14.5,\"y\":0,\"yaw\":0},\"genome\":$g1}"
	sleep 0.3
	echo '{"type":"release","slot":"e1"}'
	echo '{"type":"release","slot":"e1"}'
	sleep 0.5
} | oyk-biosphere --seed 1 --db "$tmp/none.db" --residents 2 --duration 1.5 >"$tmp/w" 2>"$tmp/err"
eq "control channel exit" $? 0
eq "embodied, by name" "$(events resident_spawned "$tmp/w" | jq -c 'select(.embodied) | [.name, .lineage, .source]' | head -1)" '["walker","0-test","agent"]'
eq "granted" "$(events embed_granted "$tmp/w" | head -1 | jq -c '[.slot, .name, (.creature_id | startswith("agent-e1-"))]')" '["e1","walker",true]'
eq "observations at 20 Hz from step 0" "$(events step_observation "$tmp/w" | jq -c 'select(.slot == "e1") | [.step, .t]' | head -3 | tr -d '\n')" '[0,0][1,0.05][2,0.1]'
eq "observation shapes" "$(events step_observation "$tmp/w" | head -1 | jq -c '[(.joint_angles | length), (.root_velocity | length), (.root_pose | length), (.neighbors | type)]')" "[$nj1,3,7,\"array\"]"
eq "neighbors within 5 m" "$(events step_observation "$tmp/w" | jq '.neighbors[].relative_position | map(. * .) | add | sqrt | select(. > 5.0)' | wc -l | tr -d ' ')" 0
eq "a taken slot refused" "$(events embed_refused "$tmp/w" | jq -r 'select(.slot == "e1") | .reason' | head -1)" "slot 'e1' is taken"
grep -q '"slot":"e2","reason":"genome: ' "$tmp/w" && ok || bad "a bad genome refused: $(events embed_refused "$tmp/w")"
eq "a slot that is not a name refused, its answer JSON" "$(events embed_refused "$tmp/w" | jq -r 'select(.slot == "e\"4") | .reason')" "slot: 1 to 15 letters, digits, '-' or '_'"
eq "an agent wanders too" "$(events embed_terminated "$tmp/w" | jq -c 'select(.slot == "e3") | .reason')" '"wandered"'
eq "released" "$(events embed_terminated "$tmp/w" | jq -c 'select(.slot == "e1") | [.reason, .steps > 0, .lifespan_s > 0]')" '["released",true,true]'
eq "released once" "$(events embed_terminated "$tmp/w" | jq -r 'select(.slot == "e1")' | grep -c released)" 1
eq "the agent is not replaced, the others stay 2" "$(frames "$tmp/w" | tail -1 | jq '[.residents | length, (map(select(.name)) | length)]' -c)" "[2,0]"
eq "frames name the agent" "$(frames "$tmp/w" | head -1 | jq -r '.residents[] | select(.name) | .name')" walker
eq "control channel quiet" "$(grep -v 'does not exist yet' "$tmp/err")" ""
# a sandbox: nobody drawn, no frames, its agent alone, ±15 m (the line
# from a file, there before the first step: --fast can run the 0.5 s out
# before a pipe's writer is scheduled)
echo "{\"type\":\"embody\",\"slot\":\"s1\",\"pose\":{\"x\":14.5,\"y\":0,\"yaw\":0},\"genome\":$g1}" >"$tmp/sbx"
$BIO --sandbox --duration 0.5 <"$tmp/sbx" >"$tmp/w" 2>"$tmp/err"
eq "sandbox exit" $? 0
eq "sandbox: no frames" "$(frames "$tmp/w" | wc -l | tr -d ' ')" 0
eq "sandbox: no stats" "$(events biosphere_stats "$tmp/w" | wc -l | tr -d ' ')" 0
eq "sandbox: only the agent" "$(events resident_spawned "$tmp/w" | jq -r .source | sort -u)" agent
eq "sandbox: 30 x 30 m, so 14.5 m is inside" "$(events embed_terminated "$tmp/w" | wc -l | tr -d ' ')" 0
eq "sandbox: no neighbours" "$(events step_observation "$tmp/w" | jq -c .neighbors | sort -u)" "[]"

# ---- gaits that last: the sustain filter and the stalled rule ----
here=$(cd "$(dirname "$0")" && pwd)
sq() { /usr/bin/python3 "$here/sq.py" "$1" "$2"; }
oyk-evolve --db "$tmp/s.db" --seed 2 --generations 1 --duration 1 --quiet >/dev/null
walker=$(sq "$tmp/s.db" "SELECT genome_id FROM lineage_best ORDER BY fitness DESC LIMIT 1 OFFSET 5")
# every genome of the record a known statue but one walker
sqlite3 "$tmp/s.db" "INSERT INTO sustain SELECT id, 15.0, 60.0, 100.0, CASE WHEN id = '$walker' THEN 5.0 ELSE 0.001 END, 0 FROM genomes"
spawns() { # FILE: how many record draws were the walker, of how many
	echo "$(jq -r "select(.type == \"resident_spawned\" and .creature_id == \"$walker\") | 1" "$1" | wc -l | tr -d ' ')/$(jq -r 'select(.type == "resident_spawned" and (.source == "lineage" or .source == "top_quartile")) | 1' "$1" | wc -l | tr -d ' ')"
}
$BIO --db "$tmp/s.db" --residents 4 --age-out 1 --duration 40 --no-frames --stall-window 0 </dev/null >"$tmp/sf" 2>"$tmp/err"; eq "filtered World" $? 0
$BIO --db "$tmp/s.db" --residents 4 --age-out 1 --duration 40 --no-frames --stall-window 0 --no-sustain-filter </dev/null >"$tmp/su" 2>"$tmp/err"; eq "plain World" $? 0
f=$(spawns "$tmp/sf") u=$(spawns "$tmp/su")
# with 3 redraws a statue is taken only when four draws in a row are statues
awk -v f="$f" -v u="$u" 'BEGIN { split(f, a, "/"); split(u, b, "/"); exit !(a[2] > 50 && b[2] > 50 && a[1] / a[2] > 3 * b[1] / b[2] && a[1] / a[2] > 0.15) }' &&
	ok || bad "the filter does not prefer the walker: filtered $f, plain $u"
eq "the measures were read, not made" "$(sq "$tmp/s.db" "SELECT count(*) FROM sustain WHERE computed_at > 0")" 0
# unknown genomes are measured once and kept in the record
sqlite3 "$tmp/s.db" "DELETE FROM sustain WHERE genome_id != '$walker'"
$BIO --db "$tmp/s.db" --residents 3 --duration 2 --no-frames </dev/null >/dev/null 2>"$tmp/err"; eq "measuring World" $? 0
n=$(sq "$tmp/s.db" "SELECT count(*) FROM sustain WHERE computed_at > 0 AND duration = 15.0 AND seconds = 60.0 AND density = 100.0")
[ "$n" -ge 1 ] && ok || bad "no measure kept in the record"
eq "a kept measure is oyk-eval's" "$(sq "$tmp/s.db" "SELECT g.genome_json FROM sustain s JOIN genomes g ON g.id = s.genome_id WHERE s.computed_at > 0 LIMIT 1" | oyk-eval --sustain | jq .sustained_distance)" \
	"$(sq "$tmp/s.db" "SELECT s.distance FROM sustain s WHERE s.computed_at > 0 LIMIT 1")"
# stalled: a brain that moves no joint, on its feet, goes after the window
jq -c '.brain.weights[1] |= map(map(0)) | .brain.biases[1] |= map(0) | .lineage = "still"' "$here/../fixtures/g4.json" >"$tmp/still.jsonl"
$BIO --db "$tmp/none.db" --residents 1 --roster "$tmp/still.jsonl" --duration 12 --stall-window 6 --no-frames </dev/null >"$tmp/st" 2>/dev/null
eq "stalled" "$(events resident_despawned "$tmp/st" | jq -r 'select(.lineage == "still") | .reason')" stalled
events resident_despawned "$tmp/st" | jq -e 'select(.lineage == "still") | .age_seconds >= 6 and .age_seconds < 8' >/dev/null && ok || bad "stalled at the window's end: $(events resident_despawned "$tmp/st" | head -1)"
events biosphere_stats "$tmp/st" | tail -1 | jq -e '.despawns_by_reason.stalled >= 1' >/dev/null && ok || bad "stats count stalled"
$BIO --db "$tmp/none.db" --residents 1 --roster "$tmp/still.jsonl" --duration 12 --stall-window 0 --no-frames </dev/null >"$tmp/st0" 2>/dev/null
eq "no stalled with the rule off" "$(events resident_despawned "$tmp/st0" | jq -r 'select(.lineage == "still") | .reason')" ""
oyk-biosphere --db "$tmp/none.db" --stall-window -1 </dev/null >/dev/null 2>&1; eq "--stall-window -1" $? 2
oyk-biosphere --db "$tmp/none.db" --sustain-min x </dev/null >/dev/null 2>&1; eq "--sustain-min x" $? 2
# the World record knows the reason
$BIO --db "$tmp/none.db" --residents 1 --roster "$tmp/still.jsonl" --duration 8 --stall-window 3 --no-frames --record "$tmp/st.rec" </dev/null >/dev/null 2>&1
eq "record: stalled" "$(sqlite3 "$tmp/st.rec" "SELECT end_reason FROM episodes WHERE lineage = 'still' ORDER BY id LIMIT 1")" stalled

echo "biosphere CLI: $pass passed, $fail failed"
[ "$fail" -eq 0 ]
