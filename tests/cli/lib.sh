# lib.sh — what every sh test of tests/cli/ shares, sourced as git's
# t/test-lib.sh is: the counters and the checks that move them.
#
#   . "$(dirname "$0")/lib.sh"
#   eq "NAME" "$(some command)" "what it must print"
#   echo "NAME: $pass passed, $fail failed"; [ "$fail" = 0 ]
pass=0 fail=0 skip=0

# one check passed; one failed, said on stderr
ok() { pass=$((pass + 1)); }
bad() { fail=$((fail + 1)); echo "FAIL: $*" >&2; }

# NAME GOT WANT: GOT is WANT exactly
eq() {
	if [ "$2" = "$3" ]; then ok; else bad "$1: got '$2', expected '$3'"; fi
}

# NAME TEXT FILE: FILE holds TEXT (fixed, not a pattern)
has() {
	if grep -qF -- "$2" "$3"; then ok; else bad "$1: no '$2' in: $(head -c 600 "$3")"; fi
}
