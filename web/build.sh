#!/bin/sh
# web/build.sh OUT — the site as oyk-serve serves it, made in OUT: web/'s
# pages, styles and modules; three.js and its OrbitControls from
# web/node_modules (pinned by web/package-lock.json; OrbitControls'
# bare 'three' import pointed at the copy beside it, as the pages have no
# import map: the server's CSP forbids inline scripts); and /docs made
# from the man pages (one source of truth) with mandoc.
set -eu
src=$(cd "$(dirname "$0")" && pwd)
root=$(dirname "$src")
out=$1
three=$src/node_modules/three
die() {
	echo "web/build.sh: $*" >&2
	exit 1
}
[ -f "$three/build/three.module.js" ] ||
	die "three.js is missing: run 'npm ci' in $src (make does)"
command -v mandoc >/dev/null 2>&1 || die "mandoc is missing (make deps)"

tmp=$out.tmp
rm -rf "$tmp"
mkdir -p "$tmp/vendor"
(cd "$src" && find . -path ./node_modules -prune -o -type f ! -name build.sh \
	! -name 'package*.json' ! -name '*.in' -print) |
	while IFS= read -r f; do
		mkdir -p "$tmp/$(dirname "$f")"
		cp "$src/$f" "$tmp/$f"
	done
cp "$three/build/three.module.js" "$three/build/three.core.js" "$tmp/vendor/"
sed "s#from 'three'#from './three.module.js'#" \
	"$three/examples/jsm/controls/OrbitControls.js" >"$tmp/vendor/OrbitControls.js"
grep -q "from './three.module.js'" "$tmp/vendor/OrbitControls.js" ||
	die "OrbitControls.js no longer imports 'three' as expected"
cp "$three/LICENSE" "$tmp/vendor/three.LICENSE.txt"
# d3-hierarchy and d3-zoom (the /tree page) with what d3-zoom needs, as
# their UMD bundles: classic scripts that fill window.d3, in the order
# tree.html loads them (their ES modules import bare names)
for m in dispatch selection color interpolate ease timer transition drag zoom hierarchy; do
	d=$src/node_modules/d3-$m
	[ -f "$d/dist/d3-$m.min.js" ] || die "d3-$m is missing: run 'npm ci' in $src (make does)"
	cp "$d/dist/d3-$m.min.js" "$tmp/vendor/"
	cp "$d/LICENSE" "$tmp/vendor/d3-$m.LICENSE.txt"
done

# /docs: the index of the tools (each man page's NAME line), then every
# page as HTML, cross-references as links within the page
toc=$tmp/toc.part
pages=$tmp/pages.part
: >"$toc"
: >"$pages"
for m in "$root"/man/oyk-*.1 "$root"/man/oyk.7; do
	name=$(basename "$m")
	name=${name%.*}
	sect=${m##*.}
	what=$(sed -n '/^\.SH NAME/{n;p;q;}' "$m" | sed 's/^.*\\- //; s/\\//g')
	printf '<li><a href="#%s">%s(%s)</a> — %s</li>\n' "$name" "$name" \
		"$sect" "$what" >>"$toc"
	printf '<section class="man" id="%s">\n' "$name" >>"$pages"
	mandoc -Thtml -Ofragment,man='#%N' "$m" >>"$pages" ||
		die "mandoc failed on $m"
	printf '</section>\n' >>"$pages"
done
awk -v toc="$toc" -v pages="$pages" '
	/@TOOLS@/ { while ((getline l < toc) > 0) print l; next }
	/@MANPAGES@/ { while ((getline l < pages) > 0) print l; next }
	{ print }' "$src/docs.html.in" >"$tmp/docs.html"
rm -f "$toc" "$pages"
rm -rf "$out"
mv "$tmp" "$out"
