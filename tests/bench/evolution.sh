#!/bin/sh
# tests/bench/evolution.sh — evolution quality, the pinned density against
# MuJoCo's default, side by side in one run (report only; a missed goal is
# printed, never fatal).
#
#  1. 5 seeds x 200 generations at 100 kg/m3 and at 1000 kg/m3: per seed
#     and as median and minimum, the best fitness at generations 50, 100
#     and 200, and the generation at which 1, 2 and 4 m were first reached
#     (goal at 100: median >= 4 m, minimum >= 2 m at generation 200); an
#     SVG of the best-fitness curves (evolution.svg in the output folder).
#  2. Random founders at both densities: median and 90th percentile.
#  3. Evaluation speed at 100 against 1000 (goal: lighter bodies cost at
#     most 3% more), interleaved rounds, best of each side.
#
# Two runs go at a time (each oyk-evolve -j 1: the record does not depend
# on -j), so the 10 runs take about 2 x 10 x 200 generations of work.
#
# Environment: OYK_BIN (the tools, set by make bench);
# OYK_BENCH_EVO_SEEDS ("1 2 3 4 5"), OYK_BENCH_EVO_GENERATIONS (200),
# OYK_BENCH_EVO_DENSITIES ("100 1000"), OYK_BENCH_EVO_DIR (keep the
# records there, and reuse a record that already has its generations;
# default: a temporary folder, the SVG in build/bench/).
set -eu
bin=${OYK_BIN:-build/bin}
seeds=${OYK_BENCH_EVO_SEEDS:-1 2 3 4 5}
gens=${OYK_BENCH_EVO_GENERATIONS:-200}
densities=${OYK_BENCH_EVO_DENSITIES:-100 1000}
here=$(cd "$(dirname "$0")" && pwd)
for t in oyk-evolve oyk-eval oyk-random; do
	[ -x "$bin/$t" ] || { echo "bench: $bin/$t is missing (make first)" >&2; exit 1; }
done
tmp=$(mktemp -d "${TMPDIR:-/tmp}/oyk-evo.XXXXXX")
trap 'rm -rf "$tmp"' EXIT
trap 'exit 130' INT
trap 'exit 143' TERM
dir=${OYK_BENCH_EVO_DIR:-$tmp}
out=${OYK_BENCH_EVO_DIR:-$(dirname "$bin")/bench}
mkdir -p "$dir" "$out"
q() { /usr/bin/python3 "$here/../cli/sq.py" "$1" "$2"; }

echo "== evolution quality: seeds $seeds, $gens generations, densities $densities =="
jobs=""
for d in $densities; do
	for s in $seeds; do
		db="$dir/d$d-s$s.db"
		if [ -f "$db" ] && [ "$(q "$db" 'SELECT count(*) FROM generations')" -ge "$gens" ] 2>/dev/null; then
			continue
		fi
		rm -f "$db" "$db-wal" "$db-shm"
		jobs="$jobs $d:$s"
	done
done
t0=$(date +%s)
# shellcheck disable=SC2086
printf '%s\n' $jobs | grep . | xargs -P 2 -I{} sh -c '
	d=${1%%:*} s=${1#*:}
	"$2/oyk-evolve" --db "$3/d$d-s$s.db" --seed "$s" --density "$d" \
		--generations "$4" -j 1 --quiet >/dev/null ||
		{ echo "bench: evolution d=$d seed $s failed" >&2; exit 255; }
	echo "  done: density $d, seed $s"' sh {} "$bin" "$dir" "$gens" ||
	{ echo "bench: an evolution failed" >&2; exit 1; }
echo "  ($(($(date +%s) - t0)) s of wall time for the runs made now)"

# founders at both densities
"$bin/oyk-random" -n 200 --seed 1 >"$tmp/founders"
for d in $densities; do
	"$bin/oyk-eval" -j 2 --density "$d" <"$tmp/founders" | jq -r .fitness >"$tmp/f$d"
done

# evaluation speed: the same 30 founders, interleaved rounds, in CPU
# seconds of the process (GNU time's %U), which other load on a shared
# machine disturbs far less than wall time
head -30 "$tmp/founders" >"$tmp/f30"
for r in 1 2 3; do
	for d in $densities; do
		/usr/bin/time -f "$d %U" -a -o "$tmp/speed" \
			"$bin/oyk-eval" -j 1 --density "$d" <"$tmp/f30" >/dev/null
	done
done

/usr/bin/python3 - "$dir" "$out/evolution.svg" "$gens" "$tmp" "$seeds" "$densities" <<'EOF'
import sqlite3, statistics, sys
d, svg, gens, tmp = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
seeds = [int(s) for s in sys.argv[5].split()]
dens = [int(x) for x in sys.argv[6].split()]
marks = [g for g in (50, 100, 200) if g <= gens] or [gens]
if gens not in marks:
    marks.append(gens)
curves = {}
for rho in dens:
    print(f"\n-- density {rho} kg/m3 --")
    print("  seed " + "".join(f" gen{g:>4}" for g in marks) + "   first >=1m >=2m >=4m")
    at = {g: [] for g in marks}
    firsts = {1: [], 2: [], 4: []}
    for s in seeds:
        con = sqlite3.connect(f"file:{d}/d{rho}-s{s}.db?mode=ro", uri=True)
        best = [r[0] for r in con.execute(
            "SELECT best_fitness FROM generations WHERE run_id = 1 ORDER BY generation")]
        con.close()
        run = []
        m = 0.0
        for b in best:
            m = max(m, b)
            run.append(m)  # best so far (elites make it monotone anyway)
        curves[(rho, s)] = run
        row = f"  {s:>4}"
        for g in marks:
            v = run[g - 1]
            at[g].append(v)
            row += f" {v:8.3f}"
        row += "         "
        for t in (1, 2, 4):
            gen = next((i for i, v in enumerate(run) if v >= t), None)
            firsts[t].append(gen)
            row += f" {'-' if gen is None else gen:>4}"
        print(row)
    for name, f in (("median", statistics.median), ("min", min)):
        row = f"  {name:>6}"[-6:]
        for g in marks:
            row += f" {f(at[g]):8.3f}"
        row += "         "
        for t in (1, 2, 4):
            got = [x for x in firsts[t] if x is not None]
            if name == "median":
                # a seed that never got there counts as past the end
                v = statistics.median([x if x is not None else 10**9 for x in firsts[t]])
                row += f" {'-' if v >= 10**9 else int(v):>4}"
            else:
                row += f" {min(got) if got else '-':>4}"
        print(row)
    fz = sorted(float(x) for x in open(f"{tmp}/f{rho}") if x.strip())
    p90 = fz[int(0.9 * (len(fz) - 1))]
    print(f"  random founders (200): median {statistics.median(fz):.3f} m, "
          f"90th percentile {p90:.3f} m, max {fz[-1]:.3f} m")
    if rho == 100:
        med, mn = statistics.median(at[marks[-1]]), min(at[marks[-1]])
        ok = med >= 4 and mn >= 2
        print(f"median best at generation {marks[-1]}, density 100: {med:.3f} m "
              f"(goal >= 4 m), minimum {mn:.3f} m (goal >= 2 m) "
              f"{'met' if ok else 'MISSED'}")

speed = {}
for line in open(f"{tmp}/speed"):
    rho, t = line.split()
    speed.setdefault(int(rho), []).append(float(t))
if 100 in speed and 1000 in speed:
    a, b = min(speed[100]), min(speed[1000])
    r = (a / b - 1) * 100
    print(f"evaluation CPU time at 100 vs 1000 kg/m3: {a:.2f} s vs {b:.2f} s for 30 "
          f"genomes, {r:+.1f}% (goal <= +3%) {'met' if r <= 3 else 'MISSED'}")

# the curves: best so far per generation, one line per seed and density
W, H, L, B = 720, 420, 60, 40
top = max(max(c) for c in curves.values()) or 1
top = max(1.0, float(int(top) + 1))
colors = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd"]
def pt(i, v):
    return (L + (W - L - 20) * i / max(1, gens - 1), H - B - (H - B - 20) * v / top)
out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" '
       f'font-family="sans-serif" font-size="12">',
       f'<rect width="{W}" height="{H}" fill="white"/>',
       f'<text x="{W/2}" y="14" text-anchor="middle">best fitness (m) by generation: '
       f'solid 100 kg/m\u00b3, dashed 1000 kg/m\u00b3</text>']
for k in range(int(top) + 1):
    x0, y = pt(0, k)
    out.append(f'<line x1="{L}" x2="{W-20}" y1="{y:.1f}" y2="{y:.1f}" stroke="#ddd"/>')
    out.append(f'<text x="{L-6}" y="{y+4:.1f}" text-anchor="end">{k}</text>')
for g in [0] + marks:
    x, y = pt(max(0, g - 1), 0)
    out.append(f'<text x="{x:.1f}" y="{H-B+16}" text-anchor="middle">{g}</text>')
for (rho, s), run in sorted(curves.items()):
    c = colors[seeds.index(s) % len(colors)]
    pts = " ".join(f"{x:.1f},{y:.1f}" for x, y in (pt(i, v) for i, v in enumerate(run)))
    dash = '' if rho == 100 else ' stroke-dasharray="5,4" opacity="0.6"'
    out.append(f'<polyline fill="none" stroke="{c}" stroke-width="1.6"{dash} points="{pts}"/>')
    if rho == 100:
        x, y = pt(len(run) - 1, run[-1])
        out.append(f'<text x="{x-4:.1f}" y="{y-4:.1f}" text-anchor="end" fill="{c}">seed {s}</text>')
out.append("</svg>")
open(svg, "w").write("\n".join(out) + "\n")
print(f"curves: {svg}")
EOF
