"""The doc test's own test: it must fail on a wrong output or a failing
command, naming the line, pass on a right one, list skips, and --update
must write the printed output back (README and man page alike)."""
import os
import re
import shutil
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
passed = failed = 0


def ok(name, cond, detail=""):
    global passed, failed
    if cond:
        passed += 1
    else:
        failed += 1
        print(f"FAIL: {name}: {detail}", file=sys.stderr)


README = """# t

```sh
$ oyk-random --seed 1 | jq -r .id
c755516e18d046d281df599833f7c80c
$ echo one; echo two >&2
one
two
$ printf 'a\\nb\\nc\\n'
a
...
$ echo 'x 12 y'
x ... y
```

```sh
$ oyk-random --seed 1 | jq -r .generation
7
```

<!-- doctest: skip it cannot run here -->
```sh
exit 1
```

```sh
true
oyk-mutate --bogus
true
```

```text
$ not run at all
```

  ```sh
  $ echo indented
  indented
  ```
"""

MAN = """.TH T 1
.SH EXAMPLES
.EX
$ echo \\(aqa\\-b\\(aq
a\\-c
.EE
.\\" doctest: unchecked it moves
.EX
$ date
Mon
.EE
"""


def main():
    tmp = tempfile.mkdtemp(prefix="oyk-doctest-self-")
    try:
        readme, man = os.path.join(tmp, "README.md"), os.path.join(tmp, "t.1")
        open(readme, "w").write(README)
        open(man, "w").write(MAN)
        r = subprocess.run(["/usr/bin/python3", os.path.join(HERE, "doctest.py"), "--file", readme,
                            "--file", man], capture_output=True, text=True, timeout=120)
        out = r.stdout
        ok("fails", r.returncode == 1, r.returncode)
        ok("the summary", re.search(r"doctest: 7 blocks, 5 passed, 3 failed, 1 not run, "
                                    r"1 output unchecked", out), out)
        ok("a wrong output: its line and a diff", f"FAIL {readme}:17: (block {readme}:17-18)" in out
           and "-7\n    +0" in out, out)
        ok("a failing script: the line that failed",
           re.search(rf"FAIL {re.escape(readme)}:27: .* the script exited 2:\n(.|\n)*"
                     r"doctest: line 28: exit status 2", out), out)
        ok("a skip, listed with its reason", f"NOT RUN {readme}:23-23: it cannot run here" in out, out)
        ok("roff escapes", f"FAIL {man}:4:" in out and "-a-c\n    +a-b" in out, out)
        ok("unchecked, listed", f"UNCHECKED {man}:9: it moves" in out, out)
        ok("ellipsis, stderr, indent pass", "FAIL " + readme + ":4" not in out
           and readme + ":12" not in out and readme + ":39" not in out, out)
        r = subprocess.run(["/usr/bin/python3", os.path.join(HERE, "doctest.py"), "--update",
                            "--file", readme, "--file", man], capture_output=True, text=True,
                           timeout=120)
        ok("--update: the README", "```sh\n$ oyk-random --seed 1 | jq -r .generation\n0\n```"
           in open(readme).read(), open(readme).read())
        ok("--update: the man page", "$ echo \\(aqa\\-b\\(aq\na\\-b\n.EE" in open(man).read(),
           open(man).read())
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"doctest self-test: {passed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
