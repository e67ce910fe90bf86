#!/bin/sh
# Install this build's oyk-eval on every host of a GNU parallel login file,
# as each host's own copy: ~/oyk/bin/oyk-eval (the login folder's
# oyk/bin), shipped by parallel's --basefile (rsync over ssh; rsync is
# needed on both ends), then run once on each host to check it.
#
#   sh examples/cluster/install.sh hosts [BIN_DIR]
#
# BIN_DIR holds the oyk-eval to ship (default: build/bin beside this
# folder, else the oyk-eval on PATH). The hosts need what it links
# (MuJoCo 2.2, Jansson: Debian's libmujoco2.2.2 and libjansson4) and jq;
# the same build of oyk-eval and MuJoCo everywhere gives the same run as
# one machine. OYK_SSH is the ssh command, as for eval.sh.
set -eu
hosts=${1:?usage: install.sh SSHLOGINFILE [BIN_DIR]}
bin=${2:-$(cd "$(dirname "$0")/../.." && pwd)/build/bin}
src=$bin/oyk-eval
[ -x "$src" ] || src=$(command -v oyk-eval) || {
	echo "install.sh: no oyk-eval in '$bin' nor on PATH" >&2
	exit 1
}
stage=$(mktemp -d "${TMPDIR:-/tmp}/oyk-install.XXXXXX")
trap 'rm -rf "$stage"' EXIT INT TERM
mkdir -p "$stage/oyk/bin"
cp "$src" "$stage/oyk/bin/oyk-eval"
# "/./" marks where the path on the hosts begins: oyk/bin/oyk-eval in the
# login folder; --tag names the host on each line of the check
parallel --will-cite --nonall --tag --sshloginfile "$hosts" \
	--ssh "${OYK_SSH:-ssh}" --basefile "$stage/./oyk/bin/oyk-eval" \
	'oyk/bin/oyk-eval --version'
