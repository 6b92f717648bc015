# HTAT -- one Makefile for the whole tree.
#
#   make            build build/htat-sim and build/htatd
#   make run        start htatd on ./var and print the page's URL
#   make test       install missing Debian packages, build, run every test,
#                   TEST_JOBS suites at a time (default: the number of CPUs);
#                   ends with the line "N passed, N failed"
#   make bench      run the benchmarks in bench/
#   make fuzz       build the libFuzzer targets and run each for FUZZ_SECONDS
#                   (30; tests/fuzz/run.sh says how to run long)
#   make models     regenerate models/ from ../shared/data, and models/frames/
#                   from models/ (see models/README.md)
#   make V=1 ...    show the commands
#   make SANITIZE=address,undefined test   build with sanitizers, into
#                   build-san/ (BUILD= overrides it), never over build/
#
# Sources are listed per module; header dependencies come from -MMD -MP.

# A sanitizer build has its own directory, so that `make SANITIZE=... test`
# after a plain `make` never links objects built without the sanitizers;
# and each build directory remembers its compiler flags ($(BUILD)/.flags):
# objects are rebuilt when OPT or SANITIZE change under the same BUILD=.
ifneq ($(SANITIZE),)
BUILD   ?= build-san
else
BUILD   ?= build
endif
PREFIX  ?= /usr/local
CC      ?= cc
CXX     ?= c++

PKGS    := jansson libxml-2.0 gsl nlopt
PKG_CFLAGS := $(patsubst -I%,-isystem %,$(shell pkg-config --cflags $(PKGS) 2>/dev/null))
# Simbody's own flags (C++ only; its -std is replaced by ours)
SIMBODY_CFLAGS := $(filter-out -std=%,$(patsubst -I%,-isystem %,$(shell pkg-config --cflags simbody 2>/dev/null)))
# SUNDIALS comes first: libSimTKmath carries an old private copy of CVODE's
# N_Vector symbols, and the executable must bind to SUNDIALS 6's.
PKG_LIBS   := -lsundials_cvode -lsundials_nvecserial \
              $(shell pkg-config --libs simbody $(PKGS) 2>/dev/null) -lglpk -lm
# What core's contract (CORE_CONTRACT) needs when htatd links it alone
HTD_CONTRACT_LIBS := $(shell pkg-config --libs jansson 2>/dev/null) -lm
# htatd's own libraries (daemon/ and api/ only)
HTD_PKGS   := sqlite3 libmicrohttpd xlsxwriter gnutls zlib
HTD_CFLAGS := $(patsubst -I%,-isystem %,$(shell pkg-config --cflags $(HTD_PKGS) 2>/dev/null))
HTD_LIBS   := $(shell pkg-config --libs $(HTD_PKGS) 2>/dev/null)
CMOCKA_CFLAGS := $(shell pkg-config --cflags cmocka 2>/dev/null)
CMOCKA_LIBS   := $(shell pkg-config --libs cmocka 2>/dev/null)

WARN    := -Wall -Wextra -Wshadow -Wstrict-prototypes -Wmissing-prototypes \
           -Wformat=2 -Wwrite-strings -Wpointer-arith -Wno-format-nonliteral \
           -Wno-format-truncation
CXXWARN := -Wall -Wextra -Wno-unused-parameter
ifeq ($(CI),true)
WARN    += -Werror
endif

OPT     ?= -O2 -g
ifneq ($(SANITIZE),)
OPT     := -O1 -g -fno-omit-frame-pointer -fsanitize=$(SANITIZE)
LDSAN   := -fsanitize=$(SANITIZE)
endif

# Where htat-sim looks for models by default ($HTAT_MODELS overrides it):
# this tree's models/ for development; the installed copy for `make install`.
MODELS_DIR ?= $(abspath models)
STATIC_DIR ?= $(abspath static)
CPPFLAGS += -Icore -Idaemon/base -Idaemon/queue -Idaemon/exec -Idaemon/htatd -Idaemon/htat-sim -Iapi -DHTAT_MODELS_DIR='"$(MODELS_DIR)"' -DHTAT_STATIC_DIR='"$(STATIC_DIR)"' -D_GNU_SOURCE
CFLAGS   += -std=c17 $(OPT) $(WARN) -MMD -MP $(PKG_CFLAGS) $(HTD_CFLAGS)
CXXFLAGS += -std=c++17 $(OPT) $(CXXWARN) -MMD -MP $(SIMBODY_CFLAGS) $(PKG_CFLAGS)
LDFLAGS  += $(LDSAN)

FLAGS_STAMP := $(BUILD)/.flags
FLAGS_NOW   := $(CC) $(CXX) $(OPT) $(LDSAN)
ifeq ($(filter clean pkgs print-build,$(MAKECMDGOALS)),)
$(shell mkdir -p $(BUILD) && { [ "$$(cat $(FLAGS_STAMP) 2>/dev/null)" = '$(FLAGS_NOW)' ] || \
	printf '%s\n' '$(FLAGS_NOW)' >$(FLAGS_STAMP); })
endif

# The libraries, checked before anything is compiled, so that a machine
# without one is told which Debian package to install rather than that
# "Simbody.h" does not exist.  pkg-config module or header = package.
CHECK_PC  := simbody=libsimbody-dev jansson=libjansson-dev libxml-2.0=libxml2-dev \
             gsl=libgsl-dev nlopt=libnlopt-dev sqlite3=libsqlite3-dev \
             libmicrohttpd=libmicrohttpd-dev xlsxwriter=libxlsxwriter-dev \
             gnutls=libgnutls28-dev zlib=zlib1g-dev
CHECK_HDR := sundials/sundials_config.h=libsundials-dev cvode/cvode.h=libsundials-dev glpk.h=libglpk-dev

ifeq ($(V),1)
Q :=
else
Q := @
endif

# The rooms of the tree (docs/development.md "Layout"): core/ is the simulation library;
# CORE_CONTRACT is the part of it without Simbody or SUNDIALS (setups, HBE
# presets, subjects, the result contract, the activity frames file) that
# htatd links.  daemon/ holds
# the two programs (htat-sim/, htatd/) and htatd's layers (base/, queue/,
# exec/); api/ sits between htatd/ and the queue.
CORE_SRC   := core/sim_err.c core/fileio.c core/population.c core/muscle.c core/model.c core/osim.c core/osim_write.c core/hbe.c \
              core/strength.c core/setup.c core/fatigue.c core/fatigue_day.c core/scale.c core/frames.c \
              core/prepare.c core/sto.c core/activity.c core/activity_check.c core/qp.c core/cmc.c core/metric.c core/effort.c \
              core/mission.c core/envelope.c
CORE_CXX   := core/mbs.cpp
CORE_CONTRACT := core/sim_err.c core/fileio.c core/population.c core/hbe.c core/setup.c core/frames.c core/metric.c \
                 core/sto.c core/activity_check.c core/envelope.c
SIM_SRC    := $(sort $(wildcard daemon/htat-sim/*.c))

# htatd: its layers and the API; everything but main() goes into
# libhtatd.a so that tests link it.
HTD_SRC    := $(sort $(wildcard daemon/base/*.c daemon/queue/*.c daemon/exec/*.c api/*.c)) \
              $(filter-out daemon/htatd/htatd.c,$(sort $(wildcard daemon/htatd/*.c)))
HTD_MAIN   := daemon/htatd/htatd.c
SCHEMA_SQL := $(sort $(wildcard schema/[0-9][0-9][0-9]_*.sql))

CORE_OBJ   := $(CORE_SRC:%.c=$(BUILD)/obj/%.o) $(CORE_CXX:%.cpp=$(BUILD)/obj/%.o)
CONTRACT_OBJ := $(CORE_CONTRACT:%.c=$(BUILD)/obj/%.o)
SIM_OBJ    := $(SIM_SRC:%.c=$(BUILD)/obj/%.o)
HTD_OBJ    := $(HTD_SRC:%.c=$(BUILD)/obj/%.o) $(BUILD)/obj/gen/schema.o

# One cmocka executable per test file; tests/ mirrors the source tree.
TEST_SRC   := $(wildcard tests/core/test_*.c tests/daemon/*/test_*.c tests/api/test_*.c)
TEST_BIN   := $(TEST_SRC:%.c=$(BUILD)/%)
BENCH_SRC  := $(wildcard bench/bench_*.c)
BENCH_BIN  := $(BENCH_SRC:%.c=$(BUILD)/%)

.PHONY: all test check bench deps clean models install debug run study study-plots
all: $(BUILD)/htat-sim $(BUILD)/htatd

# `make pkgs`: the check above; every object waits for it (order-only, so
# it never makes an object out of date).
.PHONY: pkgs print-build
print-build:
	@echo $(BUILD)
pkgs:
	$(Q)missing=""; \
	command -v pkg-config >/dev/null 2>&1 || missing=" pkg-config"; \
	for m in $(CHECK_PC); do \
		pkg-config --exists "$${m%%=*}" 2>/dev/null || missing="$$missing $${m#*=}"; \
	done; \
	for h in $(CHECK_HDR); do \
		printf '#include <%s>\n' "$${h%%=*}" | $(CC) -E -x c - >/dev/null 2>&1 || \
			case "$$missing " in *" $${h#*=} "*) ;; *) missing="$$missing $${h#*=}" ;; esac; \
	done; \
	if [ -n "$$missing" ]; then \
		echo "make: HTAT needs Debian package(s) not installed here:$$missing" >&2; \
		echo "  install them with: sh scripts/deps.sh build   (make run and make test run it themselves)" >&2; \
		echo "  or as root: apt-get install$$missing" >&2; \
		exit 1; \
	fi

$(BUILD)/libhtatcore.a: $(CORE_OBJ)
	@echo "  AR      $@"
	$(Q)ar rcs $@ $^

$(BUILD)/htat-sim: $(SIM_OBJ) $(BUILD)/libhtatcore.a
	@echo "  LD      $@"
	$(Q)$(CXX) $(LDFLAGS) -o $@ $(SIM_OBJ) $(BUILD)/libhtatcore.a $(PKG_LIBS)

$(BUILD)/libhtatd.a: $(HTD_OBJ)
	@echo "  AR      $@"
	$(Q)ar rcs $@ $^

$(BUILD)/libhtatcontract.a: $(CONTRACT_OBJ)
	@echo "  AR      $@"
	$(Q)ar rcs $@ $^

# htatd links no Simbody, SUNDIALS or C++ (a test checks nm): the numerics
# run in htat-sim processes only.
# The activity frames it serves come from models/frames/ (htat-sim frames).
$(BUILD)/htatd: $(BUILD)/obj/$(HTD_MAIN:.c=.o) $(BUILD)/libhtatd.a $(BUILD)/libhtatcontract.a
	@echo "  LD      $@"
	$(Q)$(CC) $(LDFLAGS) -o $@ $(BUILD)/obj/$(HTD_MAIN:.c=.o) $(BUILD)/libhtatd.a $(BUILD)/libhtatcontract.a \
		$(HTD_LIBS) $(HTD_CONTRACT_LIBS)

# The migrations of schema/ compiled in as strings (scripts/embed-schema.sh).
$(BUILD)/gen/schema.c: $(SCHEMA_SQL) scripts/embed-schema.sh
	@mkdir -p $(dir $@)
	@echo "  GEN     $@"
	$(Q)sh scripts/embed-schema.sh $(SCHEMA_SQL) >$@.tmp && mv $@.tmp $@

$(BUILD)/obj/gen/schema.o: $(BUILD)/gen/schema.c $(FLAGS_STAMP) | pkgs
	@mkdir -p $(dir $@)
	@echo "  CC      $<"
	$(Q)$(CC) $(CPPFLAGS) $(CFLAGS) -c -o $@ $<

$(BUILD)/obj/%.o: %.c $(FLAGS_STAMP) | pkgs
	@mkdir -p $(dir $@)
	@echo "  CC      $<"
	$(Q)$(CC) $(CPPFLAGS) $(CFLAGS) -c -o $@ $<

$(BUILD)/obj/%.o: %.cpp $(FLAGS_STAMP) | pkgs
	@mkdir -p $(dir $@)
	@echo "  CXX     $<"
	$(Q)$(CXX) $(CPPFLAGS) $(CXXFLAGS) -c -o $@ $<

$(BUILD)/tests/%: tests/%.c $(BUILD)/libhtatd.a $(BUILD)/libhtatcore.a $(FLAGS_STAMP)
	@mkdir -p $(dir $@)
	@pkg-config --exists cmocka 2>/dev/null || { \
		echo "make: the tests need the Debian package libcmocka-dev (sh scripts/deps.sh test, or make test, installs it)" >&2; \
		exit 1; }
	@echo "  TEST    $<"
	$(Q)$(CC) $(CPPFLAGS) $(CFLAGS) $(CMOCKA_CFLAGS) -Itests -MF $@.d -o $@.o -c $<
	$(Q)$(CXX) $(LDFLAGS) -o $@ $@.o $(BUILD)/libhtatd.a $(BUILD)/libhtatcore.a $(HTD_LIBS) $(PKG_LIBS) $(CMOCKA_LIBS)

# The allocation-failure test fails core's N-th allocation: core's calls of
# these functions go to the test's wrappers (tests/core/test_oom.c).
$(BUILD)/tests/core/test_oom: LDFLAGS += -Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc,--wrap=strdup,--wrap=free

$(BUILD)/bench/%: bench/%.c $(BUILD)/libhtatcore.a $(FLAGS_STAMP)
	@mkdir -p $(dir $@)
	@echo "  BENCH   $<"
	$(Q)$(CC) $(CPPFLAGS) $(CFLAGS) -MF $@.d -o $@.o -c $<
	$(Q)$(CXX) $(LDFLAGS) -o $@ $@.o $(BUILD)/libhtatcore.a $(PKG_LIBS)

# Fuzzing: one libFuzzer binary per tests/fuzz/fuzz_*.c, in $(BUILD)/fuzz/,
# built with clang, AddressSanitizer and UndefinedBehaviorSanitizer (UB
# aborts, so the fuzzer keeps the input).  The code under test is compiled
# again with clang, instrumented, into $(BUILD)/fuzz/obj/, and archived so
# that each target links only the objects it uses (core/mbs.cpp, the
# Simbody bridge, with clang++ and the same sanitizers).  Only built
# where clang is installed; `make test` then runs a short pass of each.
HAVE_CLANG   := $(shell command -v clang >/dev/null 2>&1 && echo yes)
FUZZ_SECONDS ?= 30
FUZZ_CC      := clang
FUZZ_CXX     := clang++
FUZZ_SAN     := -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer
FUZZ_CFLAGS  := -std=c17 -g -O1 $(FUZZ_SAN) $(filter-out -Wno-format-truncation,$(WARN)) -MMD -MP \
                $(PKG_CFLAGS) $(HTD_CFLAGS)
FUZZ_CXXFLAGS := -std=c++17 -g -O1 -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=all \
                -fno-omit-frame-pointer $(CXXWARN) -MMD -MP $(SIMBODY_CFLAGS) $(PKG_CFLAGS)
FUZZ_LIBS    := $(PKG_LIBS) $(HTD_LIBS)
FUZZ_SRC     := $(wildcard tests/fuzz/fuzz_*.c)
FUZZ_BIN     := $(FUZZ_SRC:tests/fuzz/%.c=$(BUILD)/fuzz/%)
FUZZ_OBJ     := $(CORE_SRC:%.c=$(BUILD)/fuzz/obj/%.o) $(HTD_SRC:%.c=$(BUILD)/fuzz/obj/%.o) \
                $(CORE_CXX:%.cpp=$(BUILD)/fuzz/obj/%.o) $(BUILD)/fuzz/obj/gen/schema.o

$(BUILD)/fuzz/libhtatfuzz.a: $(FUZZ_OBJ)
	@echo "  AR      $@"
	$(Q)ar rcs $@ $^

$(BUILD)/fuzz/obj/gen/schema.o: $(BUILD)/gen/schema.c
	@mkdir -p $(dir $@)
	@echo "  FUZZCC  $<"
	$(Q)$(FUZZ_CC) $(CPPFLAGS) $(FUZZ_CFLAGS) -c -o $@ $<

$(BUILD)/fuzz/obj/%.o: %.c
	@mkdir -p $(dir $@)
	@echo "  FUZZCC  $<"
	$(Q)$(FUZZ_CC) $(CPPFLAGS) $(FUZZ_CFLAGS) -c -o $@ $<

$(BUILD)/fuzz/obj/%.o: %.cpp
	@mkdir -p $(dir $@)
	@echo "  FUZZCXX $<"
	$(Q)$(FUZZ_CXX) $(CPPFLAGS) $(FUZZ_CXXFLAGS) -c -o $@ $<

$(BUILD)/fuzz/%: tests/fuzz/%.c $(BUILD)/fuzz/libhtatfuzz.a
	@mkdir -p $(dir $@)
	@echo "  FUZZ    $<"
	$(Q)$(FUZZ_CC) $(CPPFLAGS) $(FUZZ_CFLAGS) -Itests/fuzz -MF $@.d -c -o $@.o $<
	$(Q)$(FUZZ_CXX) $(FUZZ_SAN) -o $@ $@.o $(BUILD)/fuzz/libhtatfuzz.a $(FUZZ_LIBS)

fuzz: $(if $(HAVE_CLANG),$(FUZZ_BIN))
	$(Q)FUZZ_SECONDS=$(FUZZ_SECONDS) sh tests/fuzz/run.sh $(BUILD)

# The package check runs first in its own make so that pkg-config above sees
# what it installed.
deps:
	$(Q)sh scripts/deps.sh test

test check: deps
	$(Q)$(MAKE) --no-print-directory test-run

.PHONY: test-run
test-run: $(BUILD)/htat-sim $(BUILD)/htatd $(TEST_BIN) $(if $(HAVE_CLANG),$(FUZZ_BIN))
	$(Q)HTAT_SANITIZE=$(SANITIZE) FUZZ_SECONDS=$(FUZZ_SECONDS) $(if $(TEST_JOBS),HTAT_TEST_JOBS=$(TEST_JOBS)) \
		sh tests/run.sh $(BUILD)

# Everything the suites and the benchmarks build, without running them
# (`make build-all CI=true` is the quick check that CI's -Werror passes).
.PHONY: build-all
build-all: $(BUILD)/htat-sim $(BUILD)/htatd $(TEST_BIN) $(BENCH_BIN) $(if $(HAVE_CLANG),$(FUZZ_BIN))

bench: deps
	$(Q)$(MAKE) --no-print-directory bench-run

.PHONY: bench-run
bench-run: $(BUILD)/htat-sim $(BUILD)/htatd $(BENCH_BIN)
	$(Q)sh bench/run.sh $(BUILD)

# Regenerate the committed model files from ../shared/data (skipped where
# it is absent), then models/frames/ from models/ alone.
models: $(BUILD)/htat-sim
	$(Q)sh models/derive.sh $(BUILD)/htat-sim

debug:
	$(Q)$(MAKE) OPT="-O0 -g3" BUILD=build-debug

# make install [PREFIX=/usr/local] [DESTDIR=]: binaries, models, the page,
# the systemd unit (paths rewritten for PREFIX) and the example config
# (installed as /etc/htatd/htatd.conf only when none is there).
SYSTEMD_DIR ?= /etc/systemd/system
install:
	$(Q)sh scripts/deps.sh build
	$(Q)$(MAKE) --no-print-directory BUILD=build-install MODELS_DIR=$(PREFIX)/share/htat/models \
		STATIC_DIR=$(PREFIX)/share/htat/static build-install/htat-sim build-install/htatd
	install -d $(DESTDIR)$(PREFIX)/bin $(DESTDIR)$(PREFIX)/share/htat/models $(DESTDIR)$(PREFIX)/share/htat/static
	install -m 0755 build-install/htat-sim build-install/htatd $(DESTDIR)$(PREFIX)/bin/
	cp -r models/. $(DESTDIR)$(PREFIX)/share/htat/models/
	cp -r static/. $(DESTDIR)$(PREFIX)/share/htat/static/
	install -d $(DESTDIR)$(SYSTEMD_DIR) $(DESTDIR)/etc/htatd
	sed 's|/usr/local|$(PREFIX)|g' systemd/htatd.service >$(DESTDIR)$(SYSTEMD_DIR)/htatd.service
	sed 's|/usr/local|$(PREFIX)|g' systemd/htatd-backup.service >$(DESTDIR)$(SYSTEMD_DIR)/htatd-backup.service
	install -m 0644 systemd/htatd-backup.timer $(DESTDIR)$(SYSTEMD_DIR)/htatd-backup.timer
	chmod 0644 $(DESTDIR)$(SYSTEMD_DIR)/htatd.service
	[ -e $(DESTDIR)/etc/htatd/htatd.conf ] || install -m 0644 systemd/htatd.conf.example $(DESTDIR)/etc/htatd/htatd.conf

# make study: the HTAT study of examples/htat-study.sh on its own htatd
# (free loopback port, temporary state); tables printed, outputs and the
# plots (docs/img/ with scripts/study-plots.sh) in ./htat-study-out.
study:
	$(Q)sh scripts/deps.sh study
	$(Q)$(MAKE) --no-print-directory $(BUILD)/htat-sim $(BUILD)/htatd
	$(Q)sh scripts/study.sh $(BUILD)

study-plots:
	$(Q)sh scripts/deps.sh study
	$(Q)sh scripts/study-plots.sh

# make run: install what is missing, build, start htatd on ./var and print
# the page's URL (Ctrl-C stops it; HTAT_LISTEN=ADDR:PORT to move it).
run:
	$(Q)sh scripts/deps.sh build
	$(Q)$(MAKE) --no-print-directory $(BUILD)/htat-sim $(BUILD)/htatd
	$(Q)sh scripts/run.sh $(BUILD)

clean:
	rm -rf $(BUILD) build-debug build-install build-san

-include $(CORE_OBJ:.o=.d) $(SIM_OBJ:.o=.d) $(HTD_OBJ:.o=.d) $(BUILD)/obj/$(HTD_MAIN:.c=.d) $(TEST_BIN:=.d) $(BENCH_BIN:=.d)
-include $(FUZZ_OBJ:.o=.d) $(FUZZ_BIN:=.d)
