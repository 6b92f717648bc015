/*
 * test_static.c -- api_static_resolve on a temporary root: index.html for
 * "/" and directories, nested files, content types, and every way out of
 * the root (dot segments, hidden names, empty segments, backslashes,
 * symlinks leading outside) refused.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <errno.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "api_int.h"

/* The temporary tree: top/root is the static root, top/outside.txt lies beside it. */
struct tree {
	char top[PATH_MAX / 2];
	char root[PATH_MAX];
	char real_root[PATH_MAX];
};

static void put(const struct tree *t, const char *rel, const char *text)
{
	char p[PATH_MAX * 2];
	snprintf(p, sizeof p, "%s/%s", t->top, rel);
	FILE *f = fopen(p, "w");
	assert_non_null(f);
	fputs(text, f);
	fclose(f);
}

static void dir(const struct tree *t, const char *rel)
{
	char p[PATH_MAX * 2];
	snprintf(p, sizeof p, "%s/%s", t->top, rel);
	assert_int_equal(mkdir(p, 0755), 0);
}

static void link_to(const struct tree *t, const char *target, const char *rel)
{
	char p[PATH_MAX * 2];
	snprintf(p, sizeof p, "%s/%s", t->top, rel);
	assert_int_equal(symlink(target, p), 0);
}

static int setup(void **state)
{
	struct tree *t = calloc(1, sizeof *t);
	if (t == NULL)
		return -1;
	const char *tmp = getenv("TMPDIR");
	snprintf(t->top, sizeof t->top, "%s/test_static.XXXXXX", tmp != NULL && tmp[0] != '\0' ? tmp : "/tmp");
	if (mkdtemp(t->top) == NULL)
		return -1;
	snprintf(t->root, sizeof t->root, "%s/root", t->top);
	dir(t, "root");
	put(t, "root/index.html", "<!doctype html>");
	put(t, "root/app.js", "1");
	put(t, "root/mod.mjs", "1");
	put(t, "root/style.css", "a{}");
	put(t, "root/data.json", "{}");
	put(t, "root/logo.svg", "<svg/>");
	put(t, "root/logo.PNG", "png");
	put(t, "root/favicon.ico", "ico");
	put(t, "root/notes.txt", "n");
	put(t, "root/app.js.map", "{}");
	put(t, "root/font.woff2", "w");
	put(t, "root/blob.bin", "b");
	put(t, "root/README", "r");
	put(t, "root/.hidden", "secret");
	put(t, "root/x", "x");
	dir(t, "root/a");
	put(t, "root/a/b.html", "b");
	dir(t, "root/a/c");
	put(t, "root/a/c/index.html", "c");
	dir(t, "root/empty");
	dir(t, "root/.git");
	put(t, "root/.git/config", "git");
	put(t, "outside.txt", "outside");
	dir(t, "outside");
	put(t, "outside/index.html", "outside");
	link_to(t, "../outside.txt", "root/escape.txt");
	link_to(t, "/etc/passwd", "root/passwd");
	link_to(t, "../outside", "root/out");
	link_to(t, "a/b.html", "root/inside.html");
	link_to(t, ".git/config", "root/git.txt");
	link_to(t, "loop2", "root/loop1");
	link_to(t, "loop1", "root/loop2");
	link_to(t, "../../../outside.txt", "root/a/c/up.txt");
	if (realpath(t->root, t->real_root) == NULL)
		return -1;
	*state = t;
	return 0;
}

static int teardown(void **state)
{
	struct tree *t = *state;
	char cmd[PATH_MAX + 32];
	snprintf(cmd, sizeof cmd, "rm -rf '%s'", t->top);
	int rc = system(cmd);
	free(t);
	return rc == 0 ? 0 : -1;
}

/* Resolve url, which must give the file rel (under the real root) with content type type. */
static void ok(const struct tree *t, const char *url, const char *rel, const char *type)
{
	char *fs = NULL;
	const char *ct = NULL;
	int rc = api_static_resolve(t->root, url, &fs, &ct);
	if (rc != 0)
		fail_msg("%s: %d (%s)", url, rc, strerror(-rc));
	char want[PATH_MAX * 2];
	snprintf(want, sizeof want, "%s/%s", t->real_root, rel);
	assert_string_equal(fs, want);
	assert_string_equal(ct, type);
	free(fs);
}

/* Resolve url, which must fail with rc. */
static void refused(const struct tree *t, const char *url, int want)
{
	char *fs = (char *)"untouched";
	const char *ct = "untouched";
	int rc = api_static_resolve(t->root, url, &fs, &ct);
	if (rc != want)
		fail_msg("%s: %d, wanted %d", url, rc, want);
	assert_null(fs);
	assert_null(ct);
}

static void test_index(void **state)
{
	const struct tree *t = *state;
	ok(t, "/", "index.html", "text/html; charset=utf-8");
	ok(t, "/index.html", "index.html", "text/html; charset=utf-8");
	ok(t, "/a/c", "a/c/index.html", "text/html; charset=utf-8");
	ok(t, "/a/c/", "a/c/index.html", "text/html; charset=utf-8");
	ok(t, "/a/b.html", "a/b.html", "text/html; charset=utf-8");
	refused(t, "/empty", -ENOENT); /* a directory without index.html */
	refused(t, "/a", -ENOENT);
	refused(t, "/missing.js", -ENOENT);
	refused(t, "/a/missing/x.js", -ENOENT);
	refused(t, "/app.js/", -ENOENT);
	refused(t, "/app.js/x", -ENOENT);
}

static void test_content_types(void **state)
{
	const struct tree *t = *state;
	ok(t, "/app.js", "app.js", "text/javascript; charset=utf-8");
	ok(t, "/mod.mjs", "mod.mjs", "text/javascript; charset=utf-8");
	ok(t, "/style.css", "style.css", "text/css; charset=utf-8");
	ok(t, "/data.json", "data.json", "application/json");
	ok(t, "/logo.svg", "logo.svg", "image/svg+xml");
	ok(t, "/logo.PNG", "logo.PNG", "image/png");
	ok(t, "/favicon.ico", "favicon.ico", "image/x-icon");
	ok(t, "/notes.txt", "notes.txt", "text/plain; charset=utf-8");
	ok(t, "/app.js.map", "app.js.map", "application/json");
	ok(t, "/font.woff2", "font.woff2", "font/woff2");
	ok(t, "/blob.bin", "blob.bin", "application/octet-stream");
	ok(t, "/README", "README", "application/octet-stream");
	/* a symlink inside the root: its target's path, the asked name's type */
	ok(t, "/inside.html", "a/b.html", "text/html; charset=utf-8");
}

static void test_traversal(void **state)
{
	const struct tree *t = *state;
	static const char *const bad[] = {
	    "/../etc/passwd",
	    "/a/../../x",
	    "/./x",
	    "/.hidden",
	    "//x",
	    "/a\\b",
	    "/..",
	    "/.",
	    "/a/./b.html",
	    "/a//b.html",
	    "/.git/config",
	    "/a/..",
	    "",
	    "x",
	    "index.html",
	    "/a/b.html\x01",
	    "/\x7f",
	    "/../outside.txt",
	    "/a/c/..%2f",
	    "/a/.c",
	};
	for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
		char *fs = (char *)"untouched";
		const char *ct = "untouched";
		int rc = api_static_resolve(t->root, bad[i], &fs, &ct);
		if (rc != -EACCES && rc != -ENOENT)
			fail_msg("\"%s\": %d", bad[i], rc);
		assert_null(fs);
		assert_null(ct);
	}
	/* the text checks refuse these before the file system is asked */
	refused(t, "/../etc/passwd", -EACCES);
	refused(t, "/a/../../x", -EACCES);
	refused(t, "/./x", -EACCES);
	refused(t, "/.hidden", -EACCES);
	refused(t, "//x", -EACCES);
	refused(t, "/a\\b", -EACCES);
	refused(t, NULL, -EACCES);
	char big[PATH_MAX + 8];
	memset(big, 'a', sizeof big - 1);
	big[0] = '/';
	big[sizeof big - 1] = '\0';
	refused(t, big, -EACCES);
}

static void test_symlinks(void **state)
{
	const struct tree *t = *state;
	refused(t, "/escape.txt", -EACCES);
	refused(t, "/passwd", -EACCES);
	refused(t, "/out", -EACCES);
	refused(t, "/out/index.html", -EACCES);
	refused(t, "/a/c/up.txt", -EACCES);
	refused(t, "/git.txt", -EACCES); /* inside the root, but hidden */
	refused(t, "/loop1", -EACCES);
}

/* A root given with a trailing slash, through a symlink, or missing. */
static void test_roots(void **state)
{
	const struct tree *t = *state;
	char root[PATH_MAX * 2], lnk[PATH_MAX * 2];
	char *fs;
	const char *ct;
	snprintf(root, sizeof root, "%s/", t->root);
	assert_int_equal(api_static_resolve(root, "/x", &fs, &ct), 0);
	free(fs);
	snprintf(lnk, sizeof lnk, "%s/rootlink", t->top);
	assert_int_equal(symlink("root", lnk), 0);
	assert_int_equal(api_static_resolve(lnk, "/a/b.html", &fs, &ct), 0);
	char want[PATH_MAX * 2];
	snprintf(want, sizeof want, "%s/a/b.html", t->real_root);
	assert_string_equal(fs, want);
	free(fs);
	unlink(lnk);
	/* "/outside.txt" from a root whose name is a prefix of a sibling's ("root" and "rootx") */
	snprintf(lnk, sizeof lnk, "%s/rootx", t->top);
	assert_int_equal(mkdir(lnk, 0755), 0);
	snprintf(want, sizeof want, "%s/rootx/f.txt", t->top);
	FILE *f = fopen(want, "w");
	assert_non_null(f);
	fclose(f);
	link_to(t, "../rootx/f.txt", "root/sib.txt");
	refused(t, "/sib.txt", -EACCES);
	snprintf(root, sizeof root, "%s/nothere", t->top);
	assert_int_equal(api_static_resolve(root, "/", &fs, &ct), -ENOENT);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
	    cmocka_unit_test(test_index),    cmocka_unit_test(test_content_types), cmocka_unit_test(test_traversal),
	    cmocka_unit_test(test_symlinks), cmocka_unit_test(test_roots),
	};
	return cmocka_run_group_tests(tests, setup, teardown);
}
