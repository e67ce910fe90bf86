"""lib.py — what the Python tests of tests/cli/ share, as lib.sh is for the
sh ones (and git's t/test-lib.sh for git's): the counters and the checks
that move them.

    import lib
    from lib import ok, eq
    eq("NAME", got, want)
    print(f"NAME: {lib.passed} passed, {lib.failed} failed")
"""
import sys

passed = failed = skipped = 0


def ok(name, cond, detail=""):
    """One check: passed when cond holds, else a failure said on stderr."""
    global passed, failed
    if cond:
        passed += 1
    else:
        failed += 1
        print(f"FAIL: {name} {detail}", file=sys.stderr)
    return cond


def eq(name, got, want):
    return ok(name, got == want, f"got {got!r}, expected {want!r}")


def fail(name, detail=""):
    """A failure that is no comparison (a group that raised, say)."""
    ok(name, False, detail)


def skip(name, why):
    global skipped
    skipped += 1
    print(f"skip: {name}: {why}", file=sys.stderr)
