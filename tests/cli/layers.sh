#!/bin/sh
# layers.sh — liboyk's house (README, Development): base ← core ← record ←
# site ← cmd, with no arrow upward. Checked three ways:
#   includes   a module includes its own layer's header, or its layer's
#              private one (LAYERint.h, which includes the public one), and
#              no other oyk header; a private header is included by no one
#              outside its layer; a layer header includes only the one below;
#              SQLite, HDF5 and libwebsockets headers only where they
#              are that layer's
#   symbols    every oyk_ symbol a layer's objects use is defined in that
#              layer or below (nm over build/lib/liboyk-LAYER.a)
#   libraries  the base + core tools need no SQLite, HDF5 or libwebsockets
#              (ldd)
#
#   OYK_BIN=build/bin sh tests/cli/layers.sh     (from the repository root)
set -u
: "${OYK_BIN:?the built tools}"
lib=$(cd "$OYK_BIN/../lib" && pwd)
. "$(dirname "$0")/lib.sh"
layers="base core record site"
below() { # LAYER: it and the layers under it
	case $1 in
	base) echo base ;;
	core) echo base core ;;
	record) echo base core record ;;
	site) echo base core record site ;;
	esac
}

# ---- includes ----
prev=""
for l in $layers; do
	h=lib/$l/$l.h
	[ -f "$h" ] && ok || bad "no $h"
	got=$(sed -n 's/^#include "\(.*\)"/\1/p' "$h" | tr '\n' ' ')
	want=${prev:+$prev/$prev.h }
	[ "$got" = "$want" ] && ok || bad "$h includes '$got', expected '$want'"
	prev=$l
	for f in lib/$l/*.c; do
		inc=$(sed -n 's/^#include "\(.*\)"/\1/p' "$f" | tr '\n' ' ')
		[ "$inc" = "$l/$l.h " ] || [ "$inc" = "$l/${l}int.h " ] && ok ||
			bad "$f includes '$inc', expected '$l/$l.h' or '$l/${l}int.h'"
	done
	p=lib/$l/${l}int.h
	if [ -f "$p" ]; then
		got=$(sed -n 's/^#include "\(.*\)"/\1/p' "$p" | tr '\n' ' ')
		[ "$got" = "$l/$l.h " ] && ok || bad "$p includes '$got', expected '$l/$l.h'"
		hits=$(grep -l "#include \"$l/${l}int.h\"" cmd/*.c lib/*/*.h lib/*/*.c |
			grep -v "^lib/$l/" | tr '\n' ' ')
		[ -z "$hits" ] && ok || bad "$p included outside its layer: $hits"
	fi
done
for pair in "sqlite3.h:record site" "hdf5.h:record" "libwebsockets.h:site"; do
	h=${pair%%:*} allowed=${pair#*:}
	for l in $layers; do
		case " $allowed " in *" $l "*) continue ;; esac
		hits=$(grep -l "#include <$h>" lib/$l/*.c lib/$l/*.h 2>/dev/null | tr '\n' ' ')
		[ -z "$hits" ] && ok || bad "<$h> included in the $l layer: $hits"
	done
done

# ---- symbols ----
for l in $layers; do
	[ -f "$lib/liboyk-$l.a" ] && ok || bad "no $lib/liboyk-$l.a"
done
defined() { # LAYER...: the oyk_ symbols those archives define
	for l in "$@"; do
		nm --defined-only "$lib/liboyk-$l.a" 2>/dev/null |
			awk '$2 ~ /^[TDRB]$/ && $3 ~ /^oyk_/ { print $3 }'
	done | sort -u
}
for l in $layers; do
	defined $(below "$l") >/tmp/layers.$$.def
	nm --undefined-only "$lib/liboyk-$l.a" 2>/dev/null |
		awk '$1 == "U" && $2 ~ /^oyk_/ { print $2 }' | sort -u >/tmp/layers.$$.use
	up=$(comm -23 /tmp/layers.$$.use /tmp/layers.$$.def | tr '\n' ' ')
	[ -z "$up" ] && ok || bad "the $l layer calls upward: $up"
done
rm -f /tmp/layers.$$.def /tmp/layers.$$.use

# ---- libraries ----
for t in oyk-random oyk-mutate oyk-mjcf oyk-render; do
	libs=$(ldd "$OYK_BIN/$t" | grep -oE 'lib(sqlite3|hdf5[a-z_]*|websockets)\.so' | tr '\n' ' ')
	[ -z "$libs" ] && ok || bad "$t links $libs"
done
libs=$(ldd "$OYK_BIN/oyk-serve" | grep -oE 'libwebsockets\.so' | head -1)
[ -n "$libs" ] && ok || bad "oyk-serve without libwebsockets? (the check would see nothing)"

echo "layers: $pass passed, $fail failed"
[ "$fail" -eq 0 ]
