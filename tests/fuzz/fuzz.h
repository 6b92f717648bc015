/*
 * fuzz.h -- what the libFuzzer targets of tests/fuzz/ share: the entry
 * points' prototypes (libFuzzer declares none) and a check that aborts
 * with a message, so that a broken property is a crash the fuzzer keeps.
 */
#ifndef HTAT_FUZZ_H
#define HTAT_FUZZ_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

int LLVMFuzzerInitialize(int *argc, char ***argv);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

/* A property of the code under test: abort (a crash for libFuzzer) when it
 * does not hold.  Not assert(): it must not vanish under NDEBUG. */
#define FUZZ_CHECK(cond)                                                                                   \
	do {                                                                                               \
		if (!(cond)) {                                                                             \
			fprintf(stderr, "%s:%d: property broken: %s\n", __FILE__, __LINE__, #cond);      \
			abort();                                                                           \
		}                                                                                          \
	} while (0)

/* A NUL-terminated copy of size bytes (free()); aborts on allocation failure. */
static inline char *fuzz_strndup(const uint8_t *data, size_t size)
{
	char *s = malloc(size + 1);
	if (s == NULL)
		abort();
	for (size_t i = 0; i < size; i++)
		s[i] = (char)data[i];
	s[size] = '\0';
	return s;
}

#endif
