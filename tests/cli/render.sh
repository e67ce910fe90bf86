#!/bin/sh
# CLI tests of oyk-render: videos and stills checked with ffprobe and
# their pixels, the fitness against oyk-eval's, and the error paths (a
# genome MuJoCo cannot simulate, no GL context, no encoder). Renders are
# small (160×90, 1 s) so that software GL keeps this quick.
set -u
: "${OYK_BIN:?set OYK_BIN to the folder of the oyk-* binaries}"
PATH="$OYK_BIN:$PATH"
export PATH
here=$(cd "$(dirname "$0")" && pwd)
fix="$here/../fixtures"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT INT TERM

. "$(dirname "$0")/lib.sh"
check_status() {
	_name=$1 _want=$2
	shift 2
	sh -c "$*" >"$tmp/out" 2>"$tmp/err"
	_got=$?
	if [ "$_got" = "$_want" ]; then ok; else
		bad "$_name: exit $_got, expected $_want"; sed 's/^/  stderr: /' "$tmp/err" | head -5 >&2
	fi
}
err_has() {
	if grep -qF -- "$2" "$tmp/err"; then ok; else
		bad "$1: stderr lacks '$2'"; sed 's/^/  stderr: /' "$tmp/err" | head -5 >&2
	fi
}
probe() { # FILE ENTRY: one stream entry of the first video stream
	ffprobe -v error -select_streams v:0 -count_frames \
		-show_entries "stream=$2" -of default=nw=1:nk=1 "$1"
}
# pixel statistics of an image: "mean stddev distinct-colours"
stats() {
	ffmpeg -v error -i "$1" -f rawvideo -pix_fmt rgb24 - |
	/usr/bin/python3 -c '
import sys, math
b = sys.stdin.buffer.read()
n = len(b)
mean = sum(b) / n
sd = math.sqrt(sum((x - mean) ** 2 for x in b[::7]) / len(b[::7]))
cols = len({b[i:i + 3] for i in range(0, n, 3)})
print("%d %d %d" % (mean, sd, cols))'
}

g4="$fix/g4.json"
oyk-random --seed 3 >"$tmp/g3.json"
small="--width 160 --height 90"

# ---- the command line ----
check_status "render --help" 0 "oyk-render --help"
grep -q '^usage: oyk-render' "$tmp/out" && ok || bad "render --help: no usage line"
check_status "render --version" 0 "oyk-render --version"
grep -q '^oyk-render [0-9]' "$tmp/out" && ok || bad "render --version"
check_status "render no -o" 2 "oyk-render <$g4"
err_has "render no -o" "oyk-render: -o FILE is required"
check_status "render .avi" 2 "oyk-render -o $tmp/x.avi <$g4"
err_has "render .avi" "the name must end in .mp4, .webm, .gif or .png"
check_status "render --at video" 2 "oyk-render -o $tmp/x.mp4 --at 1 <$g4"
err_has "render --at video" "--at goes with a .png still"
check_status "render odd mp4" 2 "oyk-render -o $tmp/x.mp4 --width 161 <$g4"
err_has "render odd mp4" "a video's width and height must be even"
check_status "render --camera" 2 "oyk-render -o $tmp/x.png --camera front <$g4"
err_has "render --camera" "--camera: 'front' is not follow, side or top"
check_status "render --fps 0" 2 "oyk-render -o $tmp/x.mp4 --fps 0 <$g4"
check_status "render --width 8" 2 "oyk-render -o $tmp/x.png --width 8 <$g4"
check_status "render extra args" 2 "oyk-render -o $tmp/x.png a b"

# ---- MP4: size, rate, duration, frames; the fitness is oyk-eval's ----
check_status "render mp4" 0 "oyk-render -o $tmp/a.mp4 $small --fps 30 --duration 1 --overlay <$fix/g4.json"
eq "mp4 width" "$(probe "$tmp/a.mp4" width)" 160
eq "mp4 height" "$(probe "$tmp/a.mp4" height)" 90
eq "mp4 codec" "$(probe "$tmp/a.mp4" codec_name)" h264
eq "mp4 rate" "$(probe "$tmp/a.mp4" r_frame_rate)" 30/1
eq "mp4 frames" "$(probe "$tmp/a.mp4" nb_read_frames)" 30
eq "mp4 duration" "$(ffprobe -v error -show_entries format=duration -of default=nw=1:nk=1 "$tmp/a.mp4")" 1.000000
want=$(oyk-eval --duration 1 <"$g4" | jq -r .fitness)
eq "mp4 fitness = oyk-eval's" "$(jq -r .fitness "$tmp/out")" "$want"
eq "mp4 last frame's fitness" "$(jq -r .frame_fitness "$tmp/out")" "$want"
eq "mp4 last frame's time" "$(jq -r .frame_t "$tmp/out")" 1
eq "mp4 summary" "$(jq -c '[.type, .frames, .width, .height, .fps, .fell]' "$tmp/out")" \
	'["render_complete",30,160,90,30,false]'

# the density is oyk-eval's (a run's own, as the record keeps it)
check_status "render density" 0 "oyk-render -o $tmp/den.png $small --duration 1 --density 1000 <$g4"
eq "density fitness = oyk-eval's" "$(jq -r .fitness "$tmp/out")" "$(oyk-eval --duration 1 --density 1000 <"$g4" | jq -r .fitness)"
eq "density in the summary" "$(jq -r .density "$tmp/out")" 1000
check_status "render density env" 0 "OYK_EVAL_DENSITY=1000 oyk-render -o $tmp/den.png $small --duration 1 <$g4"
eq "density env fitness" "$(jq -r .fitness "$tmp/out")" "$(oyk-eval --duration 1 --density 1000 <"$g4" | jq -r .fitness)"
check_status "render --density 1" 2 "oyk-render -o $tmp/x.png --density 1 <$g4"

# the full 15 s (default) at a low rate: the fitness is oyk-eval's own
check_status "render 15 s" 0 "oyk-render -o $tmp/full.gif --width 32 --height 18 --fps 4 <$tmp/g3.json"
eq "15 s fitness" "$(jq -r .fitness "$tmp/out")" "$(oyk-eval <"$tmp/g3.json" | jq -r .fitness)"
eq "15 s frames" "$(jq -r .frames "$tmp/out")" 60

# a creature that falls ends its evaluation early; its video holds the
# last frame to the full length (boxes of half-height 0.10 trip the
# early-termination rule within a second)
jq -c '.body.segments |= map(.size[2] = 0.1)' "$g4" >"$tmp/fall.json"
check_status "render fell" 0 "oyk-render -o $tmp/fall.mp4 $small --duration 1 <$tmp/fall.json"
eq "fell flag" "$(jq -r .fell "$tmp/out")" true
eq "fell fitness" "$(jq -r .fitness "$tmp/out")" "$(oyk-eval --duration 1 <"$tmp/fall.json" | jq -r .fitness)"
eq "fell frames" "$(probe "$tmp/fall.mp4" nb_read_frames)" 60

# ---- WebM and GIF ----
check_status "render webm" 0 "oyk-render -o $tmp/a.webm $small --duration 0.5 <$g4"
eq "webm codec" "$(probe "$tmp/a.webm" codec_name)" vp8
eq "webm frames" "$(probe "$tmp/a.webm" nb_read_frames)" 30
eq "webm size" "$(probe "$tmp/a.webm" width)x$(probe "$tmp/a.webm" height)" 160x90
check_status "render gif" 0 "oyk-render -o $tmp/a.gif $small --duration 0.5 <$g4"
eq "gif codec" "$(probe "$tmp/a.gif" codec_name)" gif
eq "gif rate (default 50)" "$(jq -r .fps "$tmp/out")" 50
eq "gif frames" "$(probe "$tmp/a.gif" nb_read_frames)" 25

# ---- PNG: a still that is not blank, the same every time ----
check_status "render png" 0 "oyk-render -o $tmp/a.png $small --at 0.5 <$g4"
eq "png frame time" "$(jq -r .frame_t "$tmp/out")" 0.5
set -- $(stats "$tmp/a.png")
[ "$2" -ge 8 ] && ok || bad "png is flat: stddev $2"
[ "$3" -ge 64 ] && ok || bad "png has $3 colours"
check_status "render png again" 0 "oyk-render -o $tmp/b.png $small --at 0.5 <$g4"
cmp -s "$tmp/a.png" "$tmp/b.png" && ok || bad "png: two renders differ"
check_status "render png at 0" 0 "oyk-render -o $tmp/c.png $small --at 0 <$g4"
cmp -s "$tmp/a.png" "$tmp/c.png" && bad "png: t=0 and t=0.5 are the same" || ok
check_status "render png other" 0 "oyk-render -o $tmp/d.png $small --at 0.5 <$tmp/g3.json"
cmp -s "$tmp/a.png" "$tmp/d.png" && bad "png: two genomes look the same" || ok
for cam in side top; do
	check_status "render $cam" 0 "oyk-render -o $tmp/$cam.png $small --camera $cam --at 0.5 --duration 1 <$g4"
	set -- $(stats "$tmp/$cam.png")
	[ "$2" -ge 8 ] && ok || bad "$cam png is flat: stddev $2"
done
check_status "render no shadows" 0 "oyk-render -o $tmp/n.png $small --at 0.5 --no-shadows <$g4"
cmp -s "$tmp/a.png" "$tmp/n.png" && bad "png: --no-shadows changes nothing" || ok
check_status "render overlay" 0 "oyk-render -o $tmp/o.png $small --at 0.5 --overlay <$g4"
cmp -s "$tmp/a.png" "$tmp/o.png" && bad "png: the overlay draws nothing" || ok

# ---- errors ----
# a genome whose controller sends NaN (inf - inf in its first layer):
# MuJoCo cannot simulate it, as oyk-eval says too
check_status "eval unstable" 4 "oyk-eval <$fix/unstable.json"
check_status "render unstable" 4 "oyk-render -o $tmp/u.mp4 $small <$fix/unstable.json"
err_has "render unstable" "oyk-render: stdin:1: simulation unstable at t="
[ -e "$tmp/u.mp4" ] && bad "render unstable: left a file" || ok
check_status "render bad genome" 3 "echo '{\"id\":1}' | oyk-render -o $tmp/x.png"
err_has "render bad genome" "oyk-render: stdin:1:"
check_status "render no genome" 1 "oyk-render -o $tmp/x.png </dev/null"
err_has "render no genome" "oyk-render: stdin: no genome"
check_status "render two genomes" 3 "cat $g4 $g4 | oyk-render -o $tmp/two.png $small --duration 0.1"
err_has "render two genomes" "one genome per render"
[ -s "$tmp/two.png" ] && ok || bad "render two genomes: the first not rendered"
# no GL context: glvnd finds no EGL vendor, or Mesa no driver
check_status "render no egl vendor" 1 "__EGL_VENDOR_LIBRARY_FILENAMES=/nonexistent.json oyk-render -o $tmp/x.png $small <$g4"
err_has "render no egl vendor" "oyk-render: no gl context:"
check_status "render no dri driver" 1 "EGL_LOG_LEVEL=fatal LIBGL_DRIVERS_PATH=/nonexistent oyk-render -o $tmp/x.png $small <$g4"
err_has "render no dri driver" "oyk-render: no gl context:"
check_status "render no ffmpeg" 1 "OYK_FFMPEG=/nonexistent/ffmpeg oyk-render -o $tmp/x.png $small <$g4"
err_has "render no ffmpeg" "cannot run '/nonexistent/ffmpeg'"
check_status "render unwritable" 1 "oyk-render -o /nonexistent/x.png $small --duration 0.1 <$g4"
err_has "render unwritable" "oyk-render: /nonexistent/x.png: ffmpeg failed"

echo "render: $pass passed, $fail failed"
[ "$fail" = 0 ]
