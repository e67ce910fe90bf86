# oyk — build, test, bench, install. `make help` lists the targets.
#
# Output goes to build/ (build/asan/ for the sanitizer build), never into
# the source folders. Quiet unless V=1.

PREFIX  ?= /usr/local
DESTDIR ?=
BINDIR   = $(PREFIX)/bin
MANDIR   = $(PREFIX)/share/man
WEBDIR   = $(PREFIX)/share/oyk/web

# Debian packages the build, the tests, the examples and the benchmarks
# (wrk: tests/bench/rest.sh) need.
DEB_PACKAGES = gcc make pkg-config libmujoco-dev libjansson-dev \
               libsqlite3-dev libwebsockets-dev libcmocka-dev jq parallel \
               time sqlite3 python3 python3-websockets curl procps iproute2 \
               nginx openssl \
               mandoc chromium zlib1g-dev libssl-dev libhdf5-dev \
               python3-h5py python3-numpy man-db ffmpeg libegl-dev libegl1 \
               libegl-mesa0 libgl1-mesa-dri openssh-server rsync \
               slurmctld slurmd slurm-client munge clang-14 libclang-rt-14-dev \
               wrk

CC      ?= cc
PKGS     = jansson sqlite3 libwebsockets zlib libcrypto hdf5
# liboyk's four layers (lib/LAYER/, DESIGN.md), each an archive of its
# own that links only the libraries it needs, on top of those below it
LAYERS   = base core record site
LDLIBS_base   := $(shell pkg-config --libs jansson 2>/dev/null) -lm -pthread
LDLIBS_core   := -lmujoco $(shell pkg-config --libs zlib libcrypto 2>/dev/null) \
                $(LDLIBS_base)
LDLIBS_record := $(shell pkg-config --libs sqlite3 hdf5 2>/dev/null) \
                $(LDLIBS_core)
LDLIBS_site   := $(shell pkg-config --libs libwebsockets 2>/dev/null) \
                $(LDLIBS_record)
# OPT and SAN are the knobs the sanitizer build turns; CFLAGS and LDFLAGS
# stay free for the user.
OPT     ?= -O2 -g
SAN     ?=
XCFLAGS  = $(OPT) $(SAN) -std=c11 -D_GNU_SOURCE -Wall -Wextra -Werror \
           -pthread -MMD -MP -Ilib \
           $(shell pkg-config --cflags $(PKGS) 2>/dev/null) $(CFLAGS)
XLDFLAGS = $(SAN) $(LDFLAGS)
# (LDLIBS is the user's: it comes after a binary's own)

ifeq ($(V),1)
Q =
else
Q = @
endif

B        ?= build
T         = sh tests/timed.sh
LIB_SRC  := $(wildcard $(patsubst %,lib/%/*.c,$(LAYERS)))
CMD_SRC  := $(wildcard cmd/oyk-*.c)
UNIT_SRC := $(wildcard tests/unit/test_*.c)
BENCH_SRC:= $(wildcard tests/bench/*.c)
TOOLS    := $(patsubst cmd/%.c,%,$(CMD_SRC))
MAN_PAGES:= $(wildcard man/*.1 man/*.7)

LIB_OBJ  := $(patsubst %.c,$(B)/obj/%.o,$(LIB_SRC))
ARCHIVES := $(patsubst %,$(B)/lib/liboyk-%.a,$(LAYERS))
# what a binary of a layer links: its layer's archive and those below
LIBS_base   = $(B)/lib/liboyk-base.a
LIBS_core   = $(B)/lib/liboyk-core.a $(LIBS_base)
LIBS_record = $(B)/lib/liboyk-record.a $(LIBS_core)
LIBS_site   = $(B)/lib/liboyk-site.a $(LIBS_record)
# The tools that need no record and no network link base + core only;
# the others link everything up to their layer.
CORE_TOOLS   = oyk-random oyk-mutate oyk-mjcf oyk-render
RECORD_TOOLS = oyk-eval oyk-evolve oyk-export oyk-biosphere
tool_layer = $(if $(filter $(1),$(CORE_TOOLS)),core,$(if $(filter $(1),$(RECORD_TOOLS)),record,site))
# A unit test links the layer of the module it tests (test_NAME, lib/*/NAME.c)
# and those below, so that a call upward fails to link.
unit_layer = $(or $(word 2,$(subst /, ,$(wildcard lib/*/$(patsubst test_%,%,$(1)).c))),site)
BINS     := $(patsubst %,$(B)/bin/%,$(TOOLS))
UNITS    := $(patsubst tests/unit/%.c,$(B)/tests/%,$(UNIT_SRC))
BENCHES  := $(patsubst tests/bench/%.c,$(B)/bench/%,$(BENCH_SRC))

.PHONY: all help deps test test-unit test-cli test-asan test-web test-doc \
        test-clients test-cluster bench run install uninstall clean web \
        fuzz test-fuzz test-tsan
.DEFAULT_GOAL := all
.SECONDARY:
.SECONDEXPANSION:

EXAMPLES := $(B)/examples/embed-agent

all: $(ARCHIVES) $(BINS) web $(EXAMPLES)

# the embedding API's C agent: a client of the protocol, not of liboyk
$(B)/examples/embed-agent: examples/embed-agent.c
	@mkdir -p $(dir $@)
	@echo "  CC      $<"
	$(Q)$(CC) $(OPT) $(SAN) -std=c11 -D_GNU_SOURCE -Wall -Wextra -Werror \
	  -DOYK_VERSION='"$(shell sed -n 's/^#define OYK_VERSION "\(.*\)"/\1/p' lib/base/base.h)"' \
	  $(shell pkg-config --cflags libwebsockets jansson) -o $@ $< \
	  $(shell pkg-config --libs libwebsockets jansson) $(LDFLAGS)

help:
	@echo "make            build liboyk's layers (build/lib/liboyk-{base,core,record,site}.a) and build/bin/oyk-*"
	@echo "make deps       install the missing Debian packages (root or sudo)"
	@echo "make test       deps, build, unit + CLI + browser + cluster + doc + fuzz tests, the threaded parts under TSan, then unit + CLI under ASan+UBSan"
	@echo "make test-doc   run README.md's and the man pages' examples as written"
	@echo "make fuzz       run each libFuzzer harness for FUZZ_SECS s (default 60; make test-fuzz: corpora + 10 s each)"
	@echo "make bench      deps, build, run the benchmarks in tests/bench/"
	@echo "make run        deps, build, start the live site (oyk-serve)"
	@echo "make install    install binaries and man pages (PREFIX, DESTDIR)"
	@echo "make clean      remove build/"

# Install only what is missing, so a machine that has everything is left
# alone (and needs no network). Node.js and npm (for the test clients and,
# later, the pages) are taken from the machine when it has them, else from
# Debian.
deps:
	$(Q)missing=""; for p in $(DEB_PACKAGES); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q 'ok installed' \
	    || missing="$$missing $$p"; \
	done; \
	command -v node >/dev/null 2>&1 || missing="$$missing nodejs"; \
	command -v npm >/dev/null 2>&1 || missing="$$missing npm"; \
	if [ -n "$$missing" ]; then \
	  echo "deps: installing$$missing"; \
	  if [ "$$(id -u)" = 0 ]; then SUDO=; else SUDO=sudo; fi; \
	  $$SUDO apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi

$(B)/obj/%.o: %.c
	@mkdir -p $(@D)
	@$(if $(Q),echo "  CC      $<")
	$(Q)$(CC) $(XCFLAGS) -c -o $@ $<

$(foreach l,$(LAYERS),$(eval LAYER_OBJ_$(l) := \
  $(patsubst %.c,$(B)/obj/%.o,$(wildcard lib/$(l)/*.c))))
$(B)/lib/liboyk-%.a: $$(LAYER_OBJ_$$*)
	@mkdir -p $(@D)
	@$(if $(Q),echo "  AR      $@")
	$(Q)rm -f $@ && ar rcs $@ $^

# A tool whose main has parts in files of their own (cmd/serve-key.c).
PARTS_oyk-serve := $(B)/obj/cmd/serve-key.o
$(B)/bin/%: $(B)/obj/cmd/%.o $$(PARTS_$$*) $$(LIBS_$$(call tool_layer,$$*))
	@mkdir -p $(@D)
	@$(if $(Q),echo "  LD      $@")
	$(Q)$(CC) $(XCFLAGS) $(XLDFLAGS) -o $@ $< $(PARTS_$*) $(LIBS_$(call tool_layer,$*)) \
	  $(LDLIBS_$(call tool_layer,$*)) $(LDLIBS)

$(B)/tests/%: $(B)/obj/tests/unit/%.o $$(LIBS_$$(call unit_layer,$$*))
	@mkdir -p $(@D)
	@$(if $(Q),echo "  LD      $@")
	$(Q)$(CC) $(XCFLAGS) $(XLDFLAGS) -o $@ $< $(LIBS_$(call unit_layer,$*)) \
	  $(LDLIBS_$(call unit_layer,$*)) -lcmocka $(LDLIBS)

$(B)/bench/%: $(B)/obj/tests/bench/%.o $(LIBS_site)
	@mkdir -p $(@D)
	@$(if $(Q),echo "  LD      $@")
	$(Q)$(CC) $(XCFLAGS) $(XLDFLAGS) -o $@ $< $(LIBS_site) $(LDLIBS_site) $(LDLIBS)

# The site oyk-serve serves: web/ with three.js (web/package.json, pinned
# by its lock) and /docs made from the man pages, in $(B)/web.
WEB_SRC := $(shell find web -path web/node_modules -prune -o -type f -print)
web: $(B)/web/index.html
web/node_modules/.package-lock.json: web/package.json web/package-lock.json
	$(Q)cd web && npm ci --silent --no-audit --no-fund
$(B)/web/index.html: $(WEB_SRC) $(MAN_PAGES) web/node_modules/.package-lock.json
	@$(if $(Q),echo "  WEB     $(B)/web")
	$(Q)sh web/build.sh $(B)/web

# Unit tests run from the repository root so fixtures are found.
# (test_site runs the tools built beside it, in $(B)/bin)
test-unit: $(UNITS) $(BINS)
	$(Q)$(T) sh tests/run-unit.sh $(UNITS)

# The test clients' npm packages (tests/package.json, pinned by its lock);
# `make test-clients` alone installs them (examples/duckdb.mjs uses DuckDB's).
test-clients: tests/node_modules/.package-lock.json
tests/node_modules/.package-lock.json: tests/package.json tests/package-lock.json
	$(Q)cd tests && npm ci --silent --no-audit --no-fund

# The server's tests run Debian's python3, which has python3-websockets.
test-cli: $(BINS) $(UNITS) $(EXAMPLES) $(B)/bench/wsload \
          tests/node_modules/.package-lock.json
	$(Q)OYK_BIN=$(CURDIR)/$(B)/bin $(T) sh tests/cli/run.sh
	$(Q)OYK_BIN=$(CURDIR)/$(B)/bin $(T) sh tests/cli/layers.sh
	$(Q)OYK_BIN=$(CURDIR)/$(B)/bin $(T) sh tests/cli/evolve.sh
	$(Q)OYK_BIN=$(CURDIR)/$(B)/bin $(T) sh tests/cli/trajectories.sh
	$(Q)OYK_BIN=$(CURDIR)/$(B)/bin $(T) bash tests/cli/minari.sh
	$(Q)OYK_BIN=$(CURDIR)/$(B)/bin $(T) sh tests/cli/biosphere.sh
	$(Q)OYK_BIN=$(CURDIR)/$(B)/bin $(T) sh tests/cli/render.sh
	$(Q)OYK_BIN=$(CURDIR)/$(B)/bin $(T) /usr/bin/python3 tests/cli/newick.py
	$(Q)OYK_BIN=$(CURDIR)/$(B)/bin $(T) /usr/bin/python3 tests/cli/replay.py
	$(Q)OYK_BIN=$(CURDIR)/$(B)/bin $(T) /usr/bin/python3 tests/cli/serve.py
	$(Q)OYK_BIN=$(CURDIR)/$(B)/bin $(T) sh tests/cli/deploy.sh
	$(Q)OYK_BIN=$(CURDIR)/$(B)/bin $(T) /usr/bin/python3 tests/cli/embed.py
	$(Q)OYK_BIN=$(CURDIR)/$(B)/bin $(T) /usr/bin/python3 tests/cli/hostile.py
	$(Q)OYK_BIN=$(CURDIR)/$(B)/bin OYK_BENCH=$(CURDIR)/$(B)/bench \
	  $(T) /usr/bin/python3 tests/cli/streams.py
	$(Q)OYK_BIN=$(CURDIR)/$(B)/bin $(T) /usr/bin/python3 tests/cli/export.py
	$(Q)OYK_BIN=$(CURDIR)/$(B)/bin $(T) node --test tests/export/trajectories-readers.test.mjs
	$(Q)B=$(B) OYK_PQ_TEST=$(CURDIR)/$(B)/tests/test_parquet \
	  $(T) node --test tests/export/parquet-readers.test.mjs

# The pages in Debian's chromium (playwright-core) against a live
# oyk-serve, and the coordinate mapping's unit test; screenshots of every
# page in $(B)/screenshots.
test-web: $(BINS) web tests/node_modules/.package-lock.json
	$(Q)$(T) node --test tests/web/coords.test.mjs
	$(Q)OYK_BIN=$(CURDIR)/$(B)/bin $(T) node tests/web/site.mjs
	$(Q)OYK_BIN=$(CURDIR)/$(B)/bin $(T) node tests/web/agent.mjs
	$(Q)OYK_BIN=$(CURDIR)/$(B)/bin $(T) node tests/web/tree.mjs
	$(Q)OYK_BIN=$(CURDIR)/$(B)/bin $(T) node tests/web/watch.mjs

# The documentation runs as written: every sh block of README.md and every
# man page's EXAMPLES, in scratch folders, with the shortenings the harness
# documents (tests/doc/doctest.py; `--update` refreshes shown outputs).
test-doc: $(BINS) web $(EXAMPLES) $(B)/bench/wsload \
  tests/node_modules/.package-lock.json
	$(Q)OYK_BIN=$(CURDIR)/$(B)/bin PATH=$(CURDIR)/$(B)/bin:$$PATH $(T) /usr/bin/python3 tests/doc/selftest.py
	$(Q)OYK_BIN=$(CURDIR)/$(B)/bin $(T) /usr/bin/python3 tests/doc/doctest.py

# The cluster recipes on real hosts: network namespaces with their own
# sshd, and a single-node Slurm cluster (root only; skipped with a
# message otherwise). Not repeated under the sanitizers: the hosts run
# the plain build.
test-cluster: $(BINS)
	$(Q)OYK_BIN=$(CURDIR)/$(B)/bin $(T) sh tests/cli/cluster.sh
	$(Q)OYK_BIN=$(CURDIR)/$(B)/bin $(T) sh tests/cli/slurm.sh

# The same unit and CLI tests, built with AddressSanitizer and
# UndefinedBehaviorSanitizer; any report fails the run.
SAN_FLAGS = -fsanitize=address,undefined -fno-sanitize-recover=all \
            -fno-omit-frame-pointer
test-asan:
	$(Q)$(MAKE) --no-print-directory B=build/asan OPT="-O1 -g" \
	  SAN="$(SAN_FLAGS)" test-unit test-cli

# The threaded parts built with ThreadSanitizer: their unit tests, and the
# hostile clients against a TSan oyk-serve (tests/cli/tsan.sh).
TSAN_UNITS = test_child test_hub test_pool test_evalcmd test_agents \
             test_server test_peer test_meter test_sustain
test-tsan:
	$(Q)$(MAKE) --no-print-directory B=build/tsan OPT="-O1 -g" \
	  SAN="-fsanitize=thread" build/tsan/bin/oyk-serve \
	  $(patsubst %,build/tsan/tests/%,$(TSAN_UNITS))
	$(Q)TSAN_OPTIONS=halt_on_error=1:second_deadlock_stack=1 \
	  $(T) sh tests/run-unit.sh $(patsubst %,build/tsan/tests/%,$(TSAN_UNITS))
	$(Q)OYK_BIN=$(CURDIR)/$(B)/bin OYK_TSAN_SERVE=build/tsan/bin/oyk-serve \
	  $(T) sh tests/cli/tsan.sh

test: deps
	$(Q)$(MAKE) --no-print-directory all test-unit test-cli test-web \
	  test-cluster test-doc test-fuzz test-tsan
	$(Q)ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 \
	  LSAN_OPTIONS=suppressions=$(CURDIR)/tests/lsan.supp \
	  UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
	  $(MAKE) --no-print-directory test-asan
	@echo "make test: all passed (plain, TSan and ASan+UBSan builds)"

bench: deps
	$(Q)$(MAKE) --no-print-directory all $(BENCHES) tests/node_modules/.package-lock.json
	$(Q)OYK_BIN=$(CURDIR)/$(B)/bin OYK_BENCH=$(CURDIR)/$(B)/bench \
	  sh tests/bench/run.sh

# The live site on the embedded record (data/oykos.db, made when missing).
# The demo records trajectories (for the Lab's plot) at 20 Hz: about 0.5 GB
# an hour on two cores; `make run SERVE_FLAGS=` records none.
# RUN_DB and RUN_PORT move it (the doc test runs `make run` in a scratch
# folder on a free port).
SERVE_FLAGS ?= --record-trajectories --trajectory-hz 20
RUN_DB   ?= data/oykos.db
RUN_PORT ?= 8765
run: deps
	$(Q)$(MAKE) --no-print-directory all
	@echo "open http://127.0.0.1:$(RUN_PORT)/  (the Lab at /lab, the World at /world; ^C stops)"
	$(Q)$(B)/bin/oyk-serve --db $(RUN_DB) --port $(RUN_PORT) --web $(B)/web $(SERVE_FLAGS)

install: all
	$(Q)mkdir -p $(DESTDIR)$(BINDIR) $(DESTDIR)$(MANDIR)/man1 \
	  $(DESTDIR)$(MANDIR)/man7
	$(Q)for t in $(TOOLS); do \
	  install -m 755 $(B)/bin/$$t $(DESTDIR)$(BINDIR)/$$t; done
	$(Q)for m in $(MAN_PAGES); do \
	  s=$${m##*.}; install -m 644 $$m $(DESTDIR)$(MANDIR)/man$$s/; done
	$(Q)mkdir -p $(DESTDIR)$(WEBDIR) && cp -R $(B)/web/. $(DESTDIR)$(WEBDIR)/
	@echo "installed $(TOOLS) in $(DESTDIR)$(BINDIR)"

uninstall:
	$(Q)for t in $(TOOLS); do rm -f $(DESTDIR)$(BINDIR)/$$t; done
	$(Q)for m in $(MAN_PAGES); do \
	  s=$${m##*.}; rm -f $(DESTDIR)$(MANDIR)/man$$s/$${m##*/}; done
	$(Q)rm -rf $(DESTDIR)$(WEBDIR)

clean:
	$(Q)rm -rf build

include tests/fuzz/fuzz.mk

-include $(shell find $(B)/obj -name '*.d' 2>/dev/null)
