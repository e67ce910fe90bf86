#!/bin/sh
# CLI tests: the tools as a user runs them, on tiny fixtures.
# OYK_BIN points at the binaries (build/bin or build/asan/bin).
set -u
: "${OYK_BIN:?set OYK_BIN to the folder of the oyk-* binaries}"
PATH="$OYK_BIN:$PATH"
export PATH
here=$(cd "$(dirname "$0")" && pwd)
fix="$here/../fixtures"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT INT TERM

. "$(dirname "$0")/lib.sh"

# check NAME EXPECTED_STATUS CMD... : run CMD (a shell string), check status
check_status() {
	_name=$1 _want=$2
	shift 2
	sh -c "$*" >"$tmp/out" 2>"$tmp/err"
	_got=$?
	if [ "$_got" = "$_want" ]; then ok; else
		bad "$_name: exit $_got, expected $_want"; sed 's/^/  stderr: /' "$tmp/err" | head -5 >&2
	fi
}
# the last run's stderr must contain this text exactly
err_has() {
	if grep -qF -- "$2" "$tmp/err"; then ok; else
		bad "$1: stderr lacks '$2'"; sed 's/^/  stderr: /' "$tmp/err" | head -5 >&2
	fi
}
lines_of() { wc -l <"$1" | tr -d ' '; }

g4=$(cat "$fix/g4.json")

# ---- every tool: --help, --version, usage errors ----
for t in oyk-random oyk-mutate oyk-mjcf oyk-eval; do
	check_status "$t --help" 0 "$t --help"
	grep -q "^usage: $t" "$tmp/out" && ok || bad "$t --help: no usage line"
	check_status "$t --version" 0 "$t --version"
	grep -q "^$t [0-9]" "$tmp/out" && ok || bad "$t --version: no version"
	check_status "$t --bogus" 2 "$t --bogus </dev/null"
	check_status "$t extra args" 2 "$t a b </dev/null"
	if [ "$t" = oyk-random ]; then extra=a; else extra=b; fi
	err_has "$t extra args" "$t: unexpected argument '$extra'"
done
check_status "random -n bad" 2 "oyk-random -n x"
err_has "random -n bad" "oyk-random: -n: 'x' is not an integer"
check_status "random --segments 7" 2 "oyk-random --segments 7"
err_has "random --segments 7" "oyk-random: --segments: 7 is outside [3, 6]"
check_status "random --seed -1" 2 "oyk-random --seed -1"
check_status "eval -j 0" 2 "oyk-eval -j 0 </dev/null"
err_has "eval -j 0" "oyk-eval: -j: 0 is outside [1, 256]"
check_status "eval --duration 0" 2 "oyk-eval --duration 0 </dev/null"
check_status "eval --realtime alone" 2 "oyk-eval --realtime </dev/null"
err_has "eval --realtime alone" "oyk-eval: --realtime needs --frames"
check_status "mutate missing file" 1 "oyk-mutate /nonexistent/x.jsonl"
err_has "mutate missing file" "oyk-mutate: cannot open '/nonexistent/x.jsonl'"

# ---- oyk-random ----
check_status "random -n 5" 0 "oyk-random -n 5 --seed 1"
eq "random -n 5 lines" "$(lines_of "$tmp/out")" 5
cp "$tmp/out" "$tmp/r1"
oyk-random -n 5 --seed 1 >"$tmp/r2"
cmp -s "$tmp/r1" "$tmp/r2" && ok || bad "same seed, different oyk-random output"
oyk-random -n 5 --seed 2 >"$tmp/r3"
cmp -s "$tmp/r1" "$tmp/r3" && bad "different seeds, same oyk-random output" || ok
oyk-random -n 5 >"$tmp/r4"
oyk-random -n 5 >"$tmp/r5"
cmp -s "$tmp/r4" "$tmp/r5" && bad "unseeded runs are identical" || ok
eq "random founders" "$(jq -c '[.parent_id, .generation]' "$tmp/r1" | sort -u)" '[null,0]'
eq "random --segments 6" "$(oyk-random -n 4 --segments 6 --seed 3 | jq '.body.segments | length' | sort -u)" 6
eq "random ids unique" "$(jq -r .id "$tmp/r1" | sort -u | wc -l | tr -d ' ')" 5
eq "random -n 0" "$(oyk-random -n 0 | wc -c | tr -d ' ')" 0
# every founder is accepted back by the tools (the schema round-trips)
oyk-random -n 50 --seed 4 >"$tmp/r50"
oyk-mutate -n 0 <"$tmp/r50" >/dev/null 2>"$tmp/err" && ok || bad "oyk-random output rejected: $(head -1 "$tmp/err")"

# ---- oyk-mutate ----
check_status "mutate -n 3" 0 "oyk-mutate -n 3 --seed 5 <'$tmp/r1'"
eq "mutate -n 3 lines" "$(lines_of "$tmp/out")" 15
cp "$tmp/out" "$tmp/m1"
oyk-mutate -n 3 --seed 5 <"$tmp/r1" >"$tmp/m2"
cmp -s "$tmp/m1" "$tmp/m2" && ok || bad "same seed, different oyk-mutate output"
oyk-mutate -n 3 --seed 6 <"$tmp/r1" >"$tmp/m3"
cmp -s "$tmp/m1" "$tmp/m3" && bad "different seeds, same oyk-mutate output" || ok
# the same seed in two tools of a pipeline still gives new ids
eq "shared seed ids" "$(oyk-random -n 3 --seed 1 | oyk-mutate --seed 1 | jq -r 'select(.id == .parent_id) | .id')" ""
check_status "octal-looking seed" 0 "oyk-random --seed 010"
oyk-random --seed 10 | cmp -s - "$tmp/out" && ok || bad "--seed 010 is not decimal 10"
eq "mutate parents" "$(jq -r .parent_id "$tmp/m1" | uniq | tr '\n' ' ')" "$(jq -r .id "$tmp/r1" | tr '\n' ' ')"
eq "mutate generation" "$(jq .generation "$tmp/m1" | sort -u)" 1
eq "mutate no fitness" "$(jq 'has("fitness")' "$tmp/m1" | sort -u)" false
# chained: children of children are generation 2 and still valid
oyk-mutate --seed 7 <"$tmp/m1" | oyk-mutate --seed 8 >"$tmp/m4" 2>"$tmp/err" && ok || bad "chained mutate failed"
eq "chained generation" "$(jq .generation "$tmp/m4" | sort -u)" 3
# a file argument works like stdin
oyk-mutate -n 3 --seed 5 "$tmp/r1" >"$tmp/m5"
cmp -s "$tmp/m1" "$tmp/m5" && ok || bad "mutate FILE differs from stdin"

# ---- oyk-mjcf ----
check_status "mjcf g4" 0 "oyk-mjcf <'$fix/g4.json'"
cmp -s "$tmp/out" "$fix/g4.xml" && ok || bad "mjcf differs from the golden g4.xml"
check_status "mjcf two genomes" 3 "cat '$fix/g4.json' '$fix/g4.json' | oyk-mjcf"
err_has "mjcf two genomes" "oyk-mjcf: stdin:2: one genome only without --world"
cmp -s "$tmp/out" "$fix/g4.xml" && ok || bad "mjcf with a rejected second genome lost the first"
check_status "mjcf --world" 0 "oyk-mjcf --world --seed 1 <'$tmp/r1'"
eq "mjcf --world roots" "$(grep -c '<freejoint name="c[0-9]_root"/>' "$tmp/out")" 5
nv=$(jq -s 'map(.body.segments | length + 5) | add' "$tmp/r1")
eq "mjcf --world size" "$(grep -c "<size nconmax=\"75\" njmax=\"300\" nstack=\"$((12 * nv * nv + 40 * 300 + 10000))\"/>" "$tmp/out")" 1
eq "mjcf --world motors" "$(grep -c '<motor name="c[0-9]_motor_' "$tmp/out")" "$(jq -s 'map(.body.segments | length - 1) | add' "$tmp/r1")"
oyk-mjcf --world --seed 1 <"$tmp/r1" | cmp -s - "$tmp/out" && ok || bad "mjcf --world not reproducible"
check_status "mjcf empty" 1 "oyk-mjcf </dev/null"
err_has "mjcf empty" "oyk-mjcf: stdin: no genome"
check_status "mjcf only bad" 3 "echo '{}' | oyk-mjcf"
err_has "mjcf only bad" "oyk-mjcf: stdin: no valid genome"
check_status "mjcf --seed alone" 2 "oyk-mjcf --seed 1 <'$fix/g4.json'"
err_has "mjcf --seed alone" "oyk-mjcf: --seed needs --world"
oyk-random -n 65 --seed 9 >"$tmp/r65"
check_status "mjcf --world 65" 3 "oyk-mjcf --world --seed 1 <'$tmp/r65'"
err_has "mjcf --world 65" "oyk-mjcf: stdin:65: more than 64 genomes in one world"

# ---- oyk-eval ----
check_status "eval g4" 0 "oyk-eval <'$fix/g4.json'"
eq "eval g4 fitness" "$(jq .fitness "$tmp/out")" 0.01488930938644187
# at MuJoCo's default density, the records made before runs stored one
eq "eval g4 fitness at 1000" "$(oyk-eval --density 1000 "$fix/g4.json" | jq .fitness)" 0.002926404631502656
eq "eval g4 fitness from the environment" "$(OYK_EVAL_DENSITY=1000 oyk-eval "$fix/g4.json" | jq .fitness)" 0.002926404631502656
OYK_EVAL_DENSITY=1 oyk-eval "$fix/g4.json" >/dev/null 2>"$tmp/err"; eq "OYK_EVAL_DENSITY out of range" $? 2
# the record comes back unchanged but for the fitness
eq "eval keeps the genome" "$(jq -c 'del(.fitness)' "$tmp/out")" "$(jq -c . "$fix/g4.json")"
# unknown members ride along; an old fitness is replaced
echo "$g4" | jq -c '. + {tag: "x,y", fitness: 99, note: {w: 0.1, n: [1, "\u0001"]}}' | oyk-eval >"$tmp/out"
eq "eval extra member" "$(jq -c '[.tag, .fitness, .note]' "$tmp/out")" '["x,y",0.01488930938644187,{"w":0.1,"n":[1,"\u0001"]}]'
grep -qF '"note":{"w":0.1,"n":[1,"\u0001"]},"fitness":0.01488930938644187}' "$tmp/out" && ok || bad "extra members not printed as given: $(cut -c 2400- "$tmp/out")"
oyk-random -n 12 --seed 10 | oyk-mutate -n 2 --seed 11 >"$tmp/e_in"
oyk-eval -j 1 <"$tmp/e_in" >"$tmp/e1"
oyk-eval -j 2 <"$tmp/e_in" >"$tmp/e2"
oyk-eval -j 5 <"$tmp/e_in" >"$tmp/e5"
eq "eval output count" "$(lines_of "$tmp/e1")" 24
cmp -s "$tmp/e1" "$tmp/e2" && ok || bad "oyk-eval -j 1 and -j 2 differ"
cmp -s "$tmp/e1" "$tmp/e5" && ok || bad "oyk-eval -j 1 and -j 5 differ"
eq "eval order kept" "$(jq -r .id "$tmp/e2" | tr '\n' ' ')" "$(jq -r .id "$tmp/e_in" | tr '\n' ' ')"
eq "eval fitness non-negative" "$(jq '.fitness >= 0' "$tmp/e1" | sort -u)" true
oyk-eval --duration 1 <"$fix/g4.json" | jq -e '.fitness >= 0' >/dev/null && ok || bad "eval --duration"

# frames: t = 0 and 900 more at 60 Hz; the last fitness_so_far is the fitness
check_status "eval --frames" 0 "oyk-eval --frames <'$fix/g4.json'"
eq "frames count" "$(grep -c '"bodies"' "$tmp/out")" 901
eq "frames complete" "$(tail -1 "$tmp/out" | jq -c '[.type, .fitness, .steps, .fell]')" '["eval_complete",0.01488930938644187,7500,false]'
eq "frames last fitness_so_far" "$(tail -2 "$tmp/out" | head -1 | jq .fitness_so_far)" 0.01488930938644187
eq "frames shape" "$(sed -n 2p "$tmp/out" | jq -c '[keys_unsorted, (.bodies | length), (.bodies[0] | keys_unsorted), .bodies[2].id, .bodies[0].size]')" \
	'[["t","generation","creature_id","fitness_so_far","bodies"],4,["id","pos","quat","size"],"seg_2",[0.5,0.4,0.3]]'
eq "frames t" "$(sed -n 61p "$tmp/out" | jq .t)" 1
eq "frames t text" "$(sed -n 3p "$tmp/out" | cut -c1-12)" '{"t":0.034,"'
# realtime: half a second of sim time takes at least half a second
start=$(date +%s.%N)
oyk-eval --frames --realtime --duration 0.5 <"$fix/g4.json" >"$tmp/out"
end=$(date +%s.%N)
eq "realtime pacing" "$(awk -v a="$start" -v b="$end" 'BEGIN { print (b - a >= 0.5) }')" 1
eq "realtime frames" "$(grep -c '"bodies"' "$tmp/out")" 31

# ---- bad input: one message naming the record, no output for it, the
# ---- records around it still processed, exit 3 ----
bad_case() { # NAME JQ_FILTER_OR_RAW EXPECTED_MESSAGE
	name=$1 mod=$2 msg=$3
	case $mod in
	raw:*) printf '%s\n' "${mod#raw:}" >"$tmp/bad" ;;
	*) echo "$g4" | jq -c "$mod" >"$tmp/bad" ;;
	esac
	{ echo "$g4"; cat "$tmp/bad"; echo "$g4"; } >"$tmp/in"
	for t in "oyk-eval" "oyk-mutate --seed 1"; do
		tool=${t%% *}
		check_status "$tool $name" 3 "$t <'$tmp/in'"
		eq "$tool $name: others written" "$(lines_of "$tmp/out")" 2
		eq "$tool $name: one message" "$(lines_of "$tmp/err")" 1
		err_has "$tool $name" "$tool: stdin:2: $msg"
	done
}
bad_case "size" '.body.segments[2].size[1] = -0.2' 'body.segments[2].size[1]: -0.2 is outside [0.10, 0.60]'
bad_case "too few segments" '.body.segments |= .[:2]' 'body.segments: 2 segments, not 3 to 6'
bad_case "too many segments" '.body.segments += .body.segments[1:4]' 'body.segments: 7 segments, not 3 to 6'
bad_case "root joint" '.body.segments[0].joint_type = "hinge"' 'body.segments[0].joint_type: must be "free" for the root segment'
bad_case "hinge axis" '.body.segments[1].joint_axis = [0,0,2]' 'body.segments[1].joint_axis: must be one of [1, 0, 0], [0, 1, 0], [0, 0, 1]'
bad_case "brain rows" '.brain.weights[0] |= .[:15]' 'brain.weights[0]: 15 elements, not 16'
bad_case "brain cols" '.brain.weights[1][0] |= .[:3]' 'brain.weights[1][0]: 3 elements, not 16'
bad_case "architecture" '.brain.architecture = [7,16,3]' 'brain.architecture: must be [6, 16, 3] for 3 joints'
bad_case "id" '.id = "abc"' 'id: not 32 lowercase hex digits'
bad_case "parent id" '.parent_id = 5' 'parent_id: an integer, not a string'
bad_case "generation" '.generation = -3' 'generation: -3 is outside [0, 2147483646]'
bad_case "connections" '.body.connections[0].anchor = [0.1,0,0]' "body.connections[0].anchor: must be [0.25, 0.0, 0.0], the parent's +X face"
bad_case "missing brain" 'del(.brain)' 'brain: missing'
bad_case "truncated" "raw:$(echo "$g4" | cut -c1-300)" 'invalid JSON'
bad_case "array" 'raw:[1,2,3]' 'record: not a JSON object'
bad_case "string" 'raw:"genome"' 'invalid JSON'
bad_case "nan" "raw:$(echo "$g4" | sed 's/"generation":0/"generation":NaN/')" 'invalid JSON'
bad_case "overflow" "raw:$(echo "$g4" | sed 's/"size":\[0.25/"size":[1e999/')" 'invalid JSON'
bad_case "big integer" "raw:$(echo "$g4" | sed 's/"generation":0/"generation":99999999999999999999999/')" 'invalid JSON'
bad_case "duplicate key" "raw:$(echo "$g4" | sed 's/"generation":0/"generation":0,"generation":1/')" 'invalid JSON'
bad_case "invalid utf-8" "raw:$(printf '{"id":"\377"}')" 'invalid JSON'
bad_case "nesting" "raw:$(awk 'BEGIN { for (i = 0; i < 100000; i++) printf "["; for (i = 0; i < 100000; i++) printf "]" }')" 'invalid JSON'

# blank lines are skipped silently; a last line without newline counts
printf '\n%s\n   \n\n%s' "$g4" "$g4" >"$tmp/in"
check_status "blank lines" 0 "oyk-eval <'$tmp/in'"
eq "blank lines: records" "$(lines_of "$tmp/out")" 2
# a binary blob neither crashes nor hangs
head -c 65536 /dev/urandom >"$tmp/in"
check_status "random bytes" 3 "timeout 20 oyk-eval <'$tmp/in'"
check_status "random bytes mutate" 3 "timeout 20 oyk-mutate <'$tmp/in'"
# a failed write to stdout is an error
if [ -w /dev/full ]; then
	check_status "random to /dev/full" 1 "oyk-random -n 100 >/dev/full"
	err_has "random to /dev/full" "oyk-random: stdout: write error"
	check_status "eval to /dev/full" 1 "oyk-eval <'$fix/g4.json' >/dev/full"
	err_has "eval to /dev/full" "oyk-eval: stdout: write error"
	check_status "mutate to /dev/full" 1 "oyk-mutate -n 100 <'$fix/g4.json' >/dev/full"
fi

# ---- examples run as documented ----
check_status "examples/one-genome.sh" 0 "sh '$here/../../examples/one-genome.sh' '$fix/g4.json'"
grep -q 'fitness' "$tmp/out" && ok || bad "one-genome.sh printed no fitness"
check_status "examples/evolve.sh" 0 "OYK_GENERATIONS=2 OYK_POP=6 OYK_DURATION=1 sh '$here/../../examples/evolve.sh'"
grep -q 'generation 2' "$tmp/out" && ok || bad "evolve.sh did not reach generation 2"

echo "cli: $pass passed, $fail failed"
[ "$fail" -eq 0 ]
