# fuzz — coverage-guided fuzzing of the parsers and state machines
# (docs/fuzzing.md). Included from the top Makefile; everything it makes
# is under build/fuzz/, so the normal build is untouched.
#
#   make fuzz        each harness for FUZZ_SECS seconds (default 60), one
#                    after another, new inputs kept in build/fuzz/corpus/
#   make test-fuzz   each committed corpus once, then 10 s of fuzzing per
#                    harness from a fixed seed; any crash, leak or timeout
#                    fails it
#   make fuzz-NAME   one harness (NAME: embed, agents, ...) for FUZZ_SECS
#
# The harnesses are clang-14's libFuzzer; the library is rebuilt with
# clang-14 and the fuzzer's coverage instrumentation, ASan and UBSan.

FUZZ_CC     ?= clang-14
FUZZ_B      := build/fuzz
FUZZ_SECS   ?= 60
FUZZ_CHECK_SECS ?= 10
FUZZ_SAN     = -fsanitize=address,undefined -fno-sanitize-recover=all \
               -fno-omit-frame-pointer
# -Werror is the gcc build's: a warning only clang has must not stop
# the fuzzing of code that is somebody else's to change
FUZZ_CFLAGS  = -g -O1 $(FUZZ_SAN) -std=c11 -D_GNU_SOURCE -Wall -Wextra \
               -pthread -MMD -MP -Ilib \
               $(shell pkg-config --cflags $(PKGS) 2>/dev/null)

FUZZ_SRC    := $(wildcard tests/fuzz/fuzz_*.c)
FUZZ_NAMES  := $(patsubst tests/fuzz/fuzz_%.c,%,$(FUZZ_SRC))
FUZZERS     := $(patsubst %,$(FUZZ_B)/bin/fuzz_%,$(FUZZ_NAMES))
FUZZ_LIB_OBJ:= $(patsubst %.c,$(FUZZ_B)/obj/%.o,$(LIB_SRC))

.PHONY: fuzz-build $(patsubst %,fuzz-%,$(FUZZ_NAMES))

$(FUZZ_B)/obj/%.o: %.c
	@mkdir -p $(@D)
	@$(if $(Q),echo "  FUZZCC  $<")
	$(Q)$(FUZZ_CC) $(FUZZ_CFLAGS) -fsanitize=fuzzer-no-link -c -o $@ $<

$(FUZZ_B)/lib/liboyk.a: $(FUZZ_LIB_OBJ)
	@mkdir -p $(@D)
	@$(if $(Q),echo "  AR      $@")
	$(Q)rm -f $@ && ar rcs $@ $^

$(FUZZ_B)/bin/fuzz_%: tests/fuzz/fuzz_%.c tests/fuzz/fuzz.h $(FUZZ_B)/lib/liboyk.a
	@mkdir -p $(@D)
	@$(if $(Q),echo "  FUZZLD  $@")
	$(Q)$(FUZZ_CC) $(FUZZ_CFLAGS) -fsanitize=fuzzer -o $@ $< \
	  $(FUZZ_B)/lib/liboyk.a $(LDLIBS_site) $(LDLIBS)

fuzz-build: $(FUZZERS)

# one at a time, so that a core stays free for whatever else runs
fuzz: $(FUZZERS)
	$(Q)for n in $(FUZZ_NAMES); do \
	  $(T) sh tests/fuzz/run.sh fuzz $$n $(FUZZ_SECS) || exit 1; done

$(patsubst %,fuzz-%,$(FUZZ_NAMES)): fuzz-%: $(FUZZ_B)/bin/fuzz_%
	$(Q)$(T) sh tests/fuzz/run.sh fuzz $* $(FUZZ_SECS)

test-fuzz: $(FUZZERS)
	$(Q)failed=0; for n in $(FUZZ_NAMES); do \
	  $(T) sh tests/fuzz/run.sh check $$n $(FUZZ_CHECK_SECS) || failed=1; \
	done; exit $$failed

-include $(shell find $(FUZZ_B)/obj -name '*.d' 2>/dev/null)
