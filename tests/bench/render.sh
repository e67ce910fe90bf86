#!/bin/sh
# tests/bench/render.sh — oyk-render's speed, run by `make bench`.
#
# Target (issue 18): a 15 s genome at 1280×720, 60 fps, to MP4: report
# the wall time and frames per second (aim: faster than real time, 60
# frames a second). Beside it, side by side: the fixed cost (a PNG
# still: the GL context, one frame and the whole evaluation), the same
# video at 640×360, so the cost per pixel shows, and both without
# shadows. About 10 minutes on two cores. Then the cost of a /replay,
# recorded and re-simulated (tests/bench/replay.py).
#
# Environment: OYK_BIN (set by `make bench`).
set -eu
bin=${OYK_BIN:-build/bin}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT INT TERM

echo
echo "== oyk-render =="
# a genome that walks the whole 15 s (does not fall): founders of seed
# 3 onwards, the first whose evaluation runs 7,500 steps
s=3
while :; do
	"$bin/oyk-random" --seed "$s" >"$tmp/g.json"
	"$bin/oyk-eval" --frames --duration 15 <"$tmp/g.json" | tail -n 1 |
		grep -q '"steps":7500' && break
	s=$((s + 1))
	[ "$s" -lt 40 ] || { echo "bench: no founder runs 15 s" >&2; exit 1; }
done

run() { # LABEL OUT ARGS...: wall, user+sys, frames
	label=$1 out=$2
	shift 2
	/usr/bin/time -f "%e %U %S" -o "$tmp/t" \
		"$bin/oyk-render" -o "$tmp/$out" "$@" <"$tmp/g.json" >"$tmp/sum" ||
		{ echo "bench: oyk-render $label failed" >&2; exit 1; }
	read -r wall user sys <"$tmp/t"
	frames=$(sed -n 's/.*"frames":\([0-9]*\).*/\1/p' "$tmp/sum")
	awk -v l="$label" -v w="$wall" -v u="$user" -v s="$sys" -v f="$frames" 'BEGIN {
		printf "  %-34s %7.2f s wall, %7.2f s cpu, %4d frames, %6.1f frames/s, %.2fx real time\n", l ":", w, u + s, f, f / w, 15 / w
	}'
}
run "still (context + 1 frame + eval)" s.png --at 7.5
run "640x360 60 fps mp4" m.mp4 --width 640 --height 360
run "640x360 60 fps mp4 --no-shadows" n.mp4 --width 640 --height 360 --no-shadows
run "1280x720 60 fps mp4 --no-shadows" k.mp4 --no-shadows
run "1280x720 60 fps mp4 (the target)" l.mp4
ffprobe -v error -select_streams v:0 -show_entries stream=width,height,r_frame_rate,nb_frames \
	-of default=nw=1 "$tmp/l.mp4" | tr '\n' ' ' | sed 's/^/  mp4: /; s/$/\n/'
echo "  $(ls -l "$tmp/l.mp4" | awk '{ printf "%.1f MB", $5 / 1048576 }') for 15 s at 1280x720"
echo "render 1280x720 60 fps: $(awk -v w="$wall" 'BEGIN { printf "%.1f frames/s", 900 / w }')" \
	"(target >= 60, faster than real time) $(awk -v w="$wall" 'BEGIN { print (900 / w >= 60) ? "met" : "MISSED" }')"

# the server's cost of a /replay: from a recorded trajectory against
# re-simulated by an oyk-eval child, as a share of one core
echo
echo "== /replay =="
/usr/bin/python3 "$(dirname "$0")/replay.py"
