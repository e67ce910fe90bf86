"""The documentation runs as written: every shell block of README.md and
every EXAMPLES block of man/*.1 and man/*.7, run by a test.

    /usr/bin/python3 tests/doc/doctest.py [--bin DIR] [--update] [-v] [FILE[:LINE] ...]
    /usr/bin/python3 tests/doc/doctest.py --file PATH ...   (other sources: its own test)

FILE limits the run to README.md or one man page (man/oyk-eval.1); FILE:LINE
to the block that holds that line (later blocks of the file still need the
earlier ones: a FILE:LINE run runs the file's blocks up to and including
that one). --update
writes the outputs the commands printed into the sources in place of the
shown ones (for blocks without `...`), so after a change that moves every
figure (a new density) the docs are refreshed with one command; read the
diff before committing it.

Conventions for whoever writes a README section or a man page EXAMPLES
block (the README carries a short version of this in an HTML comment):

* Which blocks. README: every fenced block whose info string is `sh`
  (a block without one, or ``` text, is not shell and is not run). Man
  pages: every .EX/.EE block in the EXAMPLES section.

* Two kinds of block.
  - A transcript: lines starting with `$ ` are commands (a command goes on
    over the next lines while bash would wait for more: an open quote, a
    trailing `|` or `\\`, an open `while`); every other line is the output
    the command before it prints, stdout and stderr together, compared
    exactly (trailing blanks aside). A `...` line stands for any number of
    lines, `...` inside a line for any text. No lines after a command:
    its output is not checked (only its exit status... which is not
    checked either: a transcript shows what happens, `; echo $?` shows a
    status). A transcript's commands run one by one in one shell, so
    variables, `cd` and `$!` carry on, as in a terminal.
  - A script (no `$ ` line): run as one bash script with `set -e`; it
    passes when every command exits 0 (a pipeline counts its last command).
    A failure names the line of the source that failed.

* Where and with what. Each source file (README.md, each man page) is one
  session: its blocks run in order in one scratch folder, like a reader
  following the page from the top, so a db made by one block is there for
  the next. The folder looks like the repository root: build/ (the built
  tools and site), tests/, man/ and web/ link to the repository; examples/
  is a copy (with the port rewritten, below); data/ starts empty. The
  built tools come first on PATH. Nothing a block writes reaches the
  repository.

* A live site. A block that talks to the site (it names port 8765, runs
  examples/subscriber.py, examples/python/ or build/examples/embed-agent)
  and does not start oyk-serve itself gets one: the harness starts
  `oyk-serve --db data/oykos.db` (as `make run` does, on the session's
  data/oykos.db) before the block, waits until its record has a first
  generation (/api/lineage lists a genome), and stops it after.

* Rewrites (the only changes made to a command; each is printed with -v):
  - port: 8765 in a command becomes a free loopback port P (and P in the
    output is read back as 8765); an `oyk-serve` that serves gets
    `--port P`; the copy of examples/ has 8765 replaced by P; OYKOS_URL is
    set to the embedding endpoint on P.
  - a backgrounded `oyk-serve ... &` is followed by a wait (at most 30 s)
    until it answers, as a reader would wait before typing the next line.
  - `make run` and a foreground `oyk-serve`: run until the site answers,
    then OYK_DOCTEST_SECONDS (default 2) more, then ^C (SIGINT to its
    process group); passes when it answered and stopped within 120 s
    (the evolution commits its generation in flight first, which on a
    loaded machine takes a while).
    `make run` becomes `make -C ROOT run RUN_DB=data/oykos.db RUN_PORT=P`.
  - `--generations N` with N > 20 becomes ceil(N / OYK_DOCTEST_SCALE)
    (default 100): 50 -> 1, 200 -> 2, 400 -> 4, so a resumed run still
    gets longer. (20 generations or fewer run as written: an example with
    shown outputs of an evolution keeps to that.) An `oyk-evolve` with no --generations and no
    --resume (one that runs until stopped) gets `--generations 1`.
  - `oyk-biosphere` without --fast (real time, until ^C) and
    `examples/subscriber.py` (until ^C) run OYK_DOCTEST_SECONDS, then get
    a ^C (timeout -s INT), which counts as a success; with --fast, a `--duration T`
    over OYK_DOCTEST_SIM_SECONDS (default 20) becomes that.
  - `--realtime` (oyk-eval's 15 s paced frames) gets `--duration
    OYK_DOCTEST_SECONDS` in front of it.
  - OYKOS_TIMEOUT_S (how long examples/python/example.py runs, 600 s as
    written) is set to OYK_DOCTEST_SECONDS, and OYKOS_LATENCY_MS (the
    embedding agents' latency budget, 30 ms unless set) to 100, the
    protocol's most: on a test machine loaded by the other tests 30 ms is
    missed three times in a row now and then, and the session closes.
  - `man` runs with MANPAGER=cat; `make TARGET` runs in the repository
    (make -C ROOT TARGET).
  A command that a shortening changed (any rewrite but the port, the
  waits, a foreground oyk-serve's ^C and make's folder) and that shows an
  output has that output not compared: it is listed as such and counted,
  never passed silently. Keep shown outputs on commands that run as
  written.

* Directives, on a line just before the block (README: an HTML comment
  `<!-- doctest: ... -->`; man: a roff comment `.\\" doctest: ...`):
  - `skip REASON`: the block is not run; it is listed with REASON and
    counted. Use it only when the block truly cannot run here (another
    machine, a package that does not exist here), and say why.
  - `unchecked REASON`: the block runs and its exit status counts, but
    its shown output is not compared (it depends on the moment: a live
    counter); listed and counted.
  - `timeout S`: a command of the block may take S seconds (default 300).

* Failures name the file, the line of the command and the block's line
  range, with a unified diff of the shown output against the printed one.

Environment: OYK_BIN (the tools, default ROOT/build/bin), OYK_DOCTEST_SECONDS,
OYK_DOCTEST_SCALE, OYK_DOCTEST_SIM_SECONDS, OYK_DOCTEST_JOBS (sessions at once,
default 2), OYK_DOCTEST_KEEP=1 (keep the
scratch folder). Exit status 0 when every run block passed, 1 otherwise.
"""
import concurrent.futures
import difflib
import glob
import json
import math
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
SECONDS = float(os.environ.get("OYK_DOCTEST_SECONDS", "2"))
SCALE = int(os.environ.get("OYK_DOCTEST_SCALE", "100"))
MAX_GENERATIONS = 20
SIM_SECONDS = int(os.environ.get("OYK_DOCTEST_SIM_SECONDS", "20"))
DEFAULT_TIMEOUT = 300.0
VERBOSE = False


# ---------------------------------------------------------------- parsing

class Block:
    def __init__(self, source, start, end, lines, directives):
        self.source = source          # "README.md", "man/oyk-eval.1"
        self.start = start            # 1-based line of the first content line
        self.end = end                # 1-based line of the last content line
        self.lines = lines            # the content, unescaped
        self.directives = directives  # {"skip": reason, ...}
        self.items = []               # (line, command text, expected lines or None, first out line)
        self.indent = 0               # of a README block in a list item

    def where(self):
        return f"{self.source}:{self.start}-{self.end}"


def parse_directive(text, directives):
    m = re.match(r"\s*doctest:\s*(\w[\w-]*)\s*(.*?)\s*$", text)
    if not m:
        return False
    directives[m.group(1)] = m.group(2)
    return True


def readme_blocks(path, rel):
    blocks, lines = [], open(path).read().split("\n")
    pending, i = {}, 0
    while i < len(lines):
        line = lines[i]
        m = re.match(r"\s*<!--\s*(doctest:.*?)\s*-->\s*$", line)
        if m:
            parse_directive(m.group(1), pending)
            i += 1
            continue
        m = re.match(r"^( *)(```+|~~~+)\s*(\S*)", line)
        if m:
            indent, fence, lang = len(m.group(1)), m.group(2), m.group(3)
            j = i + 1
            while j < len(lines) and not lines[j].lstrip(" ").startswith(fence):
                j += 1
            if lang == "sh":
                # (a block in a list item: its indent is not part of it)
                body = [l[indent:] if l[:indent].strip() == "" else l for l in lines[i + 1:j]]
                blocks.append(Block(rel, i + 2, j, body, pending))
                blocks[-1].indent = indent
            pending = {}
            i = j + 1
            continue
        if line.strip():
            pending = {} if not line.lstrip().startswith("<!--") else pending
        i += 1
    return blocks


def roff_unescape(s):
    s = s.replace("\\e", "\x00")
    for a, b in (("\\-", "-"), ("\\(aq", "'"), ("\\(dq", '"'), ("\\(ga", "`"),
                 ("\\(em", "\u2014"), ("\\&", ""), ("\\ ", " "), ("\\(ti", "~"),
                 ("\\(ha", "^")):
        s = s.replace(a, b)
    return s.replace("\x00", "\\")


def roff_escape(s):
    s = s.replace("\\", "\\e").replace("-", "\\-").replace("'", "\\(aq")
    if s.startswith(".") or s.startswith("'"):
        s = "\\&" + s
    return s


def man_blocks(path, rel):
    blocks, lines = [], open(path).read().split("\n")
    in_examples, pending, i = False, {}, 0
    while i < len(lines):
        line = lines[i]
        if line.startswith(".SH"):
            in_examples = line.split(None, 1)[1:] == ["EXAMPLES"]
        elif in_examples and line.startswith('.\\"'):
            parse_directive(line[3:], pending)
        elif in_examples and line.startswith(".EX"):
            j = i + 1
            while j < len(lines) and not lines[j].startswith(".EE"):
                j += 1
            blocks.append(Block(rel, i + 2, j, [roff_unescape(l) for l in lines[i + 1:j]],
                                pending))
            pending = {}
            i = j
        i += 1
    return blocks


def bash_complete(text):
    """Whether bash has a whole command in text (it would not wait for more)."""
    if re.search(r"(\||\\|&&|\|\|)\s*$", text):
        return False
    r = subprocess.run(["bash", "-n"], input=text + "\n", capture_output=True, text=True)
    return not ("unexpected end of file" in r.stderr or "unexpected EOF" in r.stderr)


def split_transcript(block):
    """Fill block.items from a transcript: commands and the outputs after them."""
    lines, i = block.lines, 0
    while i < len(lines):
        if not lines[i].startswith("$ "):
            raise ValueError(f"{block.source}:{block.start + i}: output before any command")
        first = i
        cmd = lines[i][2:]
        i += 1
        while not bash_complete(cmd) and i < len(lines):
            cmd += "\n" + lines[i]
            i += 1
        out_first = i
        out = []
        while i < len(lines) and not lines[i].startswith("$ "):
            out.append(lines[i])
            i += 1
        block.items.append((block.start + first, cmd, out if out else None, block.start + out_first))


# ---------------------------------------------------------------- rewrites

def rewrite(cmd, port, root):
    """The documented shortenings and the port; returns (text, [what changed])."""
    notes = []
    new = cmd

    def sub(pattern, repl, note, text, flags=0):
        out, n = re.subn(pattern, repl, text, flags=flags)
        if n:
            notes.append(note)
        return out

    new = sub(r"\b8765\b", str(port), f"port 8765 -> {port}", new)
    # make run: until it serves, then ^C; on the session's record
    new = sub(r"(?m)^(\s*)make run\b([^\n#]*)",
              lambda m: (f"{m.group(1)}oyk_doctest_until_serving {port} make --no-print-directory "
                         f"-C {root} run RUN_DB=$PWD/data/oykos.db RUN_PORT={port}{m.group(2)}"),
              "make run: until it serves, then ^C", new)
    new = sub(r"(?m)^(\s*)make (?!(?:run|test)(?:\s|$))([\w-]+)",
              rf"\1make --no-print-directory -C {root} \2", "make: in the repository", new)
    new = sub(r"((?:/usr/bin/)?python3 examples/subscriber\.py)",
              rf"oyk_doctest_for {SECONDS:g} \1",
              f"examples/subscriber.py: ^C after {SECONDS:g} s", new)
    # oyk-serve that serves (not `key`): the port; backgrounded: wait for it;
    # foreground: until it serves, then ^C
    def serve(m):
        pre, prog, args, amp = m.group(1), m.group(2), m.group(3), m.group(4)
        if re.match(r"\s+key\b", args) or "--help" in args or "--version" in args:
            return m.group(0)
        args = args.rstrip()
        if amp:
            notes.append("oyk-serve &: wait until it answers")
            return f"{pre}{prog}{args} --port {port} & oyk_doctest_wait_port {port}"
        notes.append("oyk-serve: until it serves, then ^C")
        return f"{pre}oyk_doctest_until_serving {port} {prog}{args} --port {port}"
    new = re.sub(r"(?m)^(\s*)((?:\S*/)?oyk-serve)\b((?:[^\n&|;#]|&&)*)(&)?(?=\s*(?:#.*)?$)",
                 serve, new)

    def gens(m):
        n = int(m.group(2))
        if n <= MAX_GENERATIONS:
            return m.group(0)
        notes.append(f"--generations {n} -> {math.ceil(n / SCALE)}")
        return f"{m.group(1)}{math.ceil(n / SCALE)}"
    new = re.sub(r"(--generations\s+)(\d+)", gens, new)
    # an evolution that runs until stopped
    def forever(m):
        seg = m.group(0)
        if "--generations" in seg or "--resume" in seg or "--help" in seg:
            return seg
        notes.append("oyk-evolve without --generations: --generations 1")
        return seg.replace("oyk-evolve", "oyk-evolve --generations 1", 1)
    new = re.sub(r"(?:\S*/)?oyk-evolve\b[^|;&\n]*", forever, new)
    # the World in real time: a few seconds, then ^C; fast: bounded sim time
    def world(m):
        seg = m.group(0)
        if "--help" in seg or "--version" in seg:
            return seg
        if "--fast" not in seg:
            notes.append(f"oyk-biosphere in real time: ^C after {SECONDS:g} s")
            return f"oyk_doctest_for {SECONDS:g} {seg}"
        def dur(d):
            if float(d.group(2)) <= SIM_SECONDS:
                return d.group(0)
            notes.append(f"oyk-biosphere --duration {d.group(2)} -> {SIM_SECONDS}")
            return f"{d.group(1)}{SIM_SECONDS}"
        return re.sub(r"(--duration\s+)([\d.]+)", dur, seg)
    new = re.sub(r"(?:\S*/)?oyk-biosphere\b[^|;&\n]*", world, new)
    new = sub(r"(?<!--duration \d)(\s)--realtime\b", rf"\1--duration {SECONDS:g} --realtime",
              f"--realtime: --duration {SECONDS:g}", new)
    return new, notes


# rewrites that change nothing a reader would see (the port is read back)
TRANSPARENT = ("port 8765", "oyk-serve &: wait", "oyk-serve: until it serves", "make: in the")

PRELUDE = r"""
oyk_doctest_for() { # S CMD...: CMD for S seconds, then ^C (stopped so: success)
  _rc=0; timeout -s INT "$@" || _rc=$?
  [ $_rc = 124 ] && return 0; return $_rc
}
oyk_doctest_wait_port() { # PORT: until the site there answers (30 s at most)
  _i=0
  while [ $_i -lt 300 ]; do
    curl -s -o /dev/null "http://127.0.0.1:$1/api/stats" && return 0
    sleep 0.1; _i=$((_i + 1))
  done
  echo "doctest: nothing answered on port $1 within 30 s" >&2; return 1
}
oyk_doctest_until_serving() { # PORT CMD...: run until it serves, then ^C
  _port=$1; shift
  setsid "$@" &
  _pid=$!
  _i=0
  until curl -s -o /dev/null "http://127.0.0.1:$_port/api/stats"; do
    if ! kill -0 $_pid 2>/dev/null || [ $_i -ge 1200 ]; then
      echo "doctest: '$*' never answered on port $_port" >&2
      kill -TERM -- -$_pid 2>/dev/null; wait $_pid || :; return 1
    fi
    sleep 0.1; _i=$((_i + 1))
  done
  sleep "$OYK_DOCTEST_SECONDS"
  kill -INT -- -$_pid
  _i=0
  while kill -0 $_pid 2>/dev/null; do
    if [ $_i -ge 1200 ]; then
      echo "doctest: '$*' did not stop within 120 s of ^C" >&2
      kill -KILL -- -$_pid; wait $_pid || :; return 1
    fi
    sleep 0.1; _i=$((_i + 1))
  done
  wait $_pid || :
  return 0
}
"""


# ---------------------------------------------------------------- running

def free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def wants_site(block):
    text = "\n".join(block.lines)
    starts = re.search(r"(?m)^(?:\$ )?\s*(?:\S*/)?oyk-serve\b(?!\s+key)", text) or "make run" in text
    needs = re.search(r"8765|subscriber\.py|examples/python|embed-agent|OYKOS_URL", text)
    return bool(needs) and not starts


class Site:
    """oyk-serve as `make run` starts it, on the session's data/oykos.db."""

    def __init__(self, cwd, port, bin_dir):
        self.port = port
        self.log = open(os.path.join(cwd, ".doctest-site.log"), "w")
        self.proc = subprocess.Popen(
            [os.path.join(bin_dir, "oyk-serve"), "--db", "data/oykos.db", "--port", str(port),
             "--web", os.path.join(ROOT, "build", "web"), "--record-trajectories",
             "--trajectory-hz", "20"],
            cwd=cwd, stdout=self.log, stderr=subprocess.STDOUT, start_new_session=True)
        # up, and with a first generation in its record (what a reader's
        # `make run` has by the time they get to the block)
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/lineage",
                                            timeout=2) as r:
                    if json.load(r).get("genomes"):
                        return
            except (OSError, ValueError):
                if self.proc.poll() is not None:
                    break
            time.sleep(0.2)
        self.stop()
        raise RuntimeError(f"the live site on port {port} did not start, or made no "
                           "generation within 90 s (see .doctest-site.log)")

    def stop(self):
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        self.log.close()


class Shell:
    """One bash for a session; each command's output goes to a file."""

    def __init__(self, cwd, env):
        self.cwd, self.n = cwd, 0
        self.proc = subprocess.Popen(["bash", "--noprofile", "--norc"], cwd=cwd, env=env,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.DEVNULL, text=True,
                                     start_new_session=True)
        self.send(PRELUDE)

    def send(self, text):
        self.proc.stdin.write(text + "\n")
        self.proc.stdin.flush()

    def run(self, text, script, first_line, timeout):
        """Run text; returns (status, output) or raises TimeoutError."""
        self.n += 1
        base = os.path.join(self.cwd, f".doctest-{self.n}")
        with open(base + ".sh", "w") as f:
            if script:
                # the source's line numbers, for the ERR trap
                f.write("\n" * (first_line - 1) + text + "\n")
            else:
                f.write(text + "\n")
        if script:
            body = (f"( trap 'echo \"doctest: line $LINENO: exit status $?\" >&2' ERR; "
                    f"trap '_j=$(jobs -p); [ -z \"$_j\" ] || kill $_j 2>/dev/null; wait' EXIT; "
                    f"set -eE; . {base}.sh )")
        else:
            body = f"{{ . {base}.sh\n}}"
        self.send(f"{body} </dev/null >{base}.out 2>&1; echo \"@@doctest $? {self.n}\"")
        deadline = time.monotonic() + timeout
        import select
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError
            r, _, _ = select.select([self.proc.stdout], [], [], left)
            if not r:
                continue
            line = self.proc.stdout.readline()
            if not line:
                raise RuntimeError("the session's shell died")
            m = re.match(r"@@doctest (\d+) (\d+)$", line.strip())
            if m and int(m.group(2)) == self.n:
                with open(base + ".out", errors="replace") as f:
                    return int(m.group(1)), f.read()

    def end_jobs(self):
        self.send('_j=$(jobs -p); [ -z "$_j" ] || kill $_j 2>/dev/null; wait')

    def close(self):
        try:
            self.end_jobs()
            self.proc.stdin.close()
            self.proc.wait(20)
        except (subprocess.TimeoutExpired, BrokenPipeError, OSError):
            pass
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.proc.wait()


def match(expected, actual):
    """Shown lines against printed ones: `...` line = any lines, `...` in a line = any text."""
    def line_re(e):
        return re.compile("^" + ".*".join(re.escape(p) for p in e.split("...")) + "$", re.S)

    def go(ei, ai):
        if ei == len(expected):
            return ai == len(actual)
        e = expected[ei]
        if e.strip() == "...":
            return any(go(ei + 1, k) for k in range(ai, len(actual) + 1))
        if ai == len(actual):
            return False
        ok = line_re(e).match(actual[ai]) if "..." in e else e == actual[ai]
        return bool(ok) and go(ei + 1, ai + 1)
    return go(0, 0)


def norm(lines):
    lines = [l.rstrip() for l in lines]
    while lines and not lines[-1]:
        lines.pop()
    return lines


class Report:
    def __init__(self):
        self.passed = 0
        self.failed = []      # messages
        self.not_run = []     # (where, reason)
        self.unchecked = []   # (where, reason)
        self.updates = {}     # source -> [(first line, n lines, new lines)]


def make_session_dir(scratch, name, port):
    d = os.path.join(scratch, name)
    os.makedirs(os.path.join(d, "data"))
    for link in ("build", "tests", "man", "web", "docs"):
        if os.path.exists(os.path.join(ROOT, link)):
            os.symlink(os.path.join(ROOT, link), os.path.join(d, link))
    shutil.copytree(os.path.join(ROOT, "examples"), os.path.join(d, "examples"),
                    ignore=shutil.ignore_patterns("__pycache__"))
    for path in glob.glob(os.path.join(d, "examples", "**", "*"), recursive=True):
        if os.path.isfile(path) and path.endswith((".py", ".sh", ".mjs", ".md")):
            text = open(path).read()
            if "8765" in text:
                open(path, "w").write(text.replace("8765", str(port)))
    return d


def run_session(source, blocks, scratch, bin_dir, report, upto=None):
    port = free_port()
    name = source.replace("/", "_")
    cwd = make_session_dir(scratch, name, port)
    env = dict(os.environ)
    env["PATH"] = bin_dir + os.pathsep + env.get("PATH", "")
    env.update(OYK_DOCTEST_SECONDS=f"{SECONDS:g}", OYKOS_TIMEOUT_S=f"{SECONDS:g}",
               OYKOS_LATENCY_MS="100",
               OYKOS_URL=f"ws://127.0.0.1:{port}/embed/v1", MANPAGER="cat", PAGER="cat",
               OYK_DOCTEST_PORT=str(port), HOME=cwd)
    env.pop("OYK_DB", None)
    shell = Shell(cwd, env)
    dead = None
    try:
        for block in blocks:
            if upto is not None and block.start > upto:
                break
            if "skip" in block.directives:
                report.not_run.append((block.where(), block.directives["skip"]))
                continue
            if dead:
                report.not_run.append((block.where(), dead))
                continue
            timeout = float(block.directives.get("timeout", DEFAULT_TIMEOUT))
            site = None
            try:
                if wants_site(block):
                    try:
                        site = Site(cwd, port, bin_dir)
                    except RuntimeError as e:
                        report.failed.append(f"{block.where()}: {e}")
                        continue
                dead = run_block(block, shell, port, timeout, report)
            finally:
                if site:
                    site.stop()
            if not dead:
                shell.end_jobs()
    finally:
        shell.close()


def run_block(block, shell, port, timeout, report):
    script = not any(l.startswith("$ ") for l in block.lines)
    if script:
        items = [(block.start, "\n".join(block.lines), None, None)]
    else:
        split_transcript(block)
        items = block.items
    for line, cmd, expected, out_line in items:
        text, notes = rewrite(cmd, port, ROOT)
        for k, l in enumerate(cmd.split("\n")):
            if re.match(r"\s*make test(?:\s|$)", l):
                report.not_run.append((f"{block.source}:{line + k}",
                                       "`make test` is not run: it is what runs this harness"))
        text = re.sub(r"(?m)^(\s*)make test(?:\s.*)?$", r"\1: make test runs this harness", text)
        if VERBOSE:
            print(f"  {block.source}:{line}: {cmd.splitlines()[0][:70]}" +
                  (f"  [{'; '.join(notes)}]" if notes else ""))
        t0 = time.monotonic()
        try:
            status, out = shell.run(text, script, line, timeout)
        except TimeoutError:
            report.failed.append(f"{block.source}:{line}: (block {block.where()}) "
                                 f"`{cmd.splitlines()[0]}` did not finish within {timeout:g} s")
            return f"not run: an earlier block of {block.source} timed out"
        except RuntimeError as e:
            report.failed.append(f"{block.source}:{line}: (block {block.where()}) {e}")
            return "not run: the session's shell died"
        took = time.monotonic() - t0
        if VERBOSE:
            print(f"    exit {status}, {took:.1f} s")
        out = re.sub(rf"\b{port}\b", "8765", out)
        actual = norm(out.split("\n"))
        if script:
            if status != 0:
                report.failed.append(
                    f"{block.source}:{line}: (block {block.where()}) the script exited {status}:\n"
                    + "\n".join("    " + l for l in actual[-15:]))
            else:
                report.passed += 1
            continue
        if expected is None:
            report.passed += 1
            continue
        expected = norm(expected)
        shortened = [n for n in notes if not n.startswith(TRANSPARENT)]
        if shortened:
            notes = shortened
            report.unchecked.append((f"{block.source}:{line}",
                                     "output not compared: the command was shortened ("
                                     + "; ".join(notes) + ")"))
            continue
        if "unchecked" in block.directives:
            report.unchecked.append((f"{block.source}:{line}", block.directives["unchecked"]))
            continue
        if match(expected, actual):
            report.passed += 1
            continue
        diff = "\n".join("    " + d for d in difflib.unified_diff(
            expected, actual, "shown", "printed", lineterm="", n=2))
        report.failed.append(f"{block.source}:{line}: (block {block.where()}) `{cmd.splitlines()[0]}`"
                             f" printed something other than shown (exit {status}):\n{diff}")
        if not any("..." in e for e in expected):
            report.updates.setdefault(block.source, []).append(
                (out_line, len(expected), [" " * block.indent + l if l else l for l in actual]))
    return None


def write_updates(report):
    for source, changes in report.updates.items():
        path = os.path.join(ROOT, source)
        lines = open(path).read().split("\n")
        man = not source.endswith(".md")
        for first, n, new in sorted(changes, reverse=True):
            lines[first - 1:first - 1 + n] = [roff_escape(l) if man else l for l in new]
        open(path, "w").write("\n".join(lines))
        print(f"doctest: updated {len(changes)} shown output(s) in {source}")


def main(argv):
    global VERBOSE
    bin_dir = os.environ.get("OYK_BIN", os.path.join(ROOT, "build", "bin"))
    update, wanted, files = False, [], []
    args = list(argv)
    while args:
        a = args.pop(0)
        if a == "--bin":
            bin_dir = args.pop(0)
        elif a == "--update":
            update = True
        elif a == "--file":  # another source, for the harness's own test
            files.append(os.path.abspath(args.pop(0)))
        elif a == "-v":
            VERBOSE = True
        elif a in ("-h", "--help"):
            print(__doc__)
            return 0
        else:
            wanted.append(a)
    bin_dir = os.path.abspath(bin_dir)
    sources = ["README.md"] + sorted(os.path.relpath(p, ROOT) for p in
                                     glob.glob(os.path.join(ROOT, "man", "*.[17]")))
    if files:
        sources = files
    selected = {}
    for w in wanted:
        f, _, line = w.partition(":")
        f = os.path.relpath(os.path.abspath(f), ROOT) if os.path.exists(f) else f
        if f not in sources:
            print(f"doctest: no such source '{w}' (README.md or man/PAGE)", file=sys.stderr)
            return 2
        selected[f] = int(line) if line else None
    report = Report()
    scratch = tempfile.mkdtemp(prefix="oyk-doctest-")
    t0 = time.monotonic()
    nblocks = 0
    # Sessions are independent (a folder and a port each): OYK_DOCTEST_JOBS
    # of them at once (default 2), README.md (the longest) first. Each
    # keeps its own report; they are merged in the sources' order.
    todo = []
    for source in sources:
        if selected and source not in selected:
            continue
        path = os.path.join(ROOT, source)
        blocks = readme_blocks(path, source) if source.endswith(".md") else man_blocks(path, source)
        nblocks += len(blocks)
        todo.append((source, blocks, Report()))

    def one(item):
        source, blocks, own = item
        s0 = time.monotonic()
        run_session(source, blocks, scratch, bin_dir, own, selected.get(source))
        print(f"doctest: {source}: {len(blocks)} blocks, {time.monotonic() - s0:.0f} s",
              flush=True)

    jobs = max(1, int(os.environ.get("OYK_DOCTEST_JOBS", "2")))
    try:
        with concurrent.futures.ThreadPoolExecutor(jobs) as pool:
            for f in [pool.submit(one, item) for item in todo]:
                f.result()
    finally:
        for _, _, own in todo:
            report.passed += own.passed
            report.failed += own.failed
            report.not_run += own.not_run
            report.unchecked += own.unchecked
            for k, v in own.updates.items():
                report.updates.setdefault(k, []).extend(v)
        if os.environ.get("OYK_DOCTEST_KEEP"):
            print(f"doctest: scratch kept in {scratch}")
        else:
            shutil.rmtree(scratch, ignore_errors=True)
    for where, why in report.not_run:
        print(f"doctest: NOT RUN {where}: {why}")
    for where, why in report.unchecked:
        print(f"doctest: UNCHECKED {where}: {why}")
    for f in report.failed:
        print(f"doctest: FAIL {f}")
    if update:
        write_updates(report)
    print(f"doctest: {nblocks} blocks, {report.passed} passed, {len(report.failed)} failed, "
          f"{len(report.not_run)} not run, {len(report.unchecked)} output unchecked "
          f"({time.monotonic() - t0:.0f} s)")
    return 1 if report.failed else 0


if __name__ == "__main__":
    # a TERM unwinds like ^C: the sessions' shells and sites are stopped
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    sys.exit(main(sys.argv[1:]))
