/*
 * skip.h -- report one cmocka test as a TAP skip, found by its function.
 *
 * cmocka 1.1's skip() prints "not ok", which tests/run.sh counts as a
 * failure; a skip is therefore a passing test whose name carries the TAP
 * directive ("ok N - name # SKIP reason").  tap_skip() finds the test in
 * the array by its function, not by its place, so adding a test after it
 * cannot make another test the one skipped; a function not in the array
 * ends the binary with a failure rather than skipping nothing.
 * Include after <cmocka.h>.
 */
#ifndef HTAT_TESTS_SKIP_H
#define HTAT_TESTS_SKIP_H

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

static inline void tap_skipped(void **state)
{
	(void)state;
}

/* Make the test of tests[0..n) that runs fn a skip with the reason fmt.
 * The new name lives in static storage until exit (at most TAP_SKIPS skips
 * per binary; LeakSanitizer would call a heap copy held only by main's
 * array a leak). */
#define TAP_SKIPS 8
static inline void tap_skip(struct CMUnitTest *tests, size_t n, CMUnitTestFunction fn, const char *fmt, ...)
	__attribute__((format(printf, 4, 5)));
static inline void tap_skip(struct CMUnitTest *tests, size_t n, CMUnitTestFunction fn, const char *fmt, ...)
{
	for (size_t i = 0; i < n; i++) {
		if (tests[i].test_func != fn)
			continue;
		char reason[512];
		va_list ap;
		va_start(ap, fmt);
		vsnprintf(reason, sizeof reason, fmt, ap);
		va_end(ap);
		static char names[TAP_SKIPS][768];
		static int used;
		if (used == TAP_SKIPS) {
			fprintf(stderr, "tap_skip: more than %d skips\n", TAP_SKIPS);
			exit(1);
		}
		char *name = names[used++];
		snprintf(name, sizeof names[0], "%s # SKIP %s", tests[i].name, reason);
		tests[i].name = name;
		tests[i].test_func = tap_skipped;
		tests[i].setup_func = NULL;
		tests[i].teardown_func = NULL;
		tests[i].initial_state = NULL;
		return;
	}
	fprintf(stderr, "tap_skip: the test to skip is not in the array\n");
	exit(1);
}

#endif
