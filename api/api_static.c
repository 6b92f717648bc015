/*
 * api_static.c -- mapping a URL path onto a file of static/ (the web page)
 * and naming its content type.  The path is checked twice: as text (no
 * "..", ".", empty or hidden segments, backslashes or control bytes) and
 * then as the file it resolves to (realpath, which follows every symlink,
 * must stay under the real root, with no hidden segment below it).  Nothing
 * here opens or serves the file, parses HTTP or touches the database.
 */
#include <errno.h>
#include <limits.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>

#include "api_int.h"

/* Content types by file name extension (compared without case). */
static const struct {
	const char *ext;
	const char *type;
} content_types[] = {
    {".html", "text/html; charset=utf-8"},
    {".css", "text/css; charset=utf-8"},
    {".js", "text/javascript; charset=utf-8"},
    {".mjs", "text/javascript; charset=utf-8"},
    {".json", "application/json"},
    {".svg", "image/svg+xml"},
    {".png", "image/png"},
    {".ico", "image/x-icon"},
    {".txt", "text/plain; charset=utf-8"},
    {".map", "application/json"},
    {".woff2", "font/woff2"},
};

/* The content type of a file name; application/octet-stream when unknown. */
static const char *content_type_of(const char *name)
{
	const char *slash = strrchr(name, '/');
	const char *dot = strrchr(slash != NULL ? slash : name, '.');
	if (dot != NULL)
		for (size_t i = 0; i < sizeof content_types / sizeof content_types[0]; i++)
			if (strcasecmp(dot, content_types[i].ext) == 0)
				return content_types[i].type;
	return "application/octet-stream";
}

/* Whether the URL path is acceptable as text: "/" then segments that are
 * not empty, not hidden (".", ".." and ".name" included) and free of
 * backslashes and control bytes; one trailing "/" is allowed. */
static int url_path_ok(const char *p)
{
	if (p[0] != '/')
		return 0;
	for (const char *s = p + 1; *s != '\0';) {
		const char *e = strchr(s, '/');
		size_t n = e != NULL ? (size_t)(e - s) : strlen(s);
		if (n == 0 || s[0] == '.')
			return 0;
		for (size_t i = 0; i < n; i++)
			if (s[i] == '\\' || (unsigned char)s[i] < 0x20 || s[i] == 0x7f)
				return 0;
		if (e == NULL)
			break;
		s = e + 1;
	}
	return 1;
}

/* Whether path is rroot or under it (a '/' boundary) with no hidden segment below rroot. */
static int under_root(const char *rroot, const char *path)
{
	size_t n = strlen(rroot);
	if (strcmp(rroot, "/") == 0)
		n = 0;
	else if (strncmp(path, rroot, n) != 0 || (path[n] != '/' && path[n] != '\0'))
		return 0;
	for (const char *s = path + n; (s = strchr(s, '/')) != NULL;) {
		s++;
		if (*s == '.')
			return 0;
	}
	return 1;
}

/* realpath(3) as a negative errno: -ENOENT when the file is not there,
 * -EACCES when it may not be looked at (or loops), -ENOMEM. */
static int resolve(const char *path, char **out)
{
	*out = realpath(path, NULL);
	if (*out != NULL)
		return 0;
	switch (errno) {
	case ENOMEM:
		return -ENOMEM;
	case EACCES:
	case ELOOP:
		return -EACCES;
	default:
		return -ENOENT;
	}
}

/* path + suffix, malloc'd; NULL on allocation failure. */
static char *join(const char *path, const char *suffix)
{
	size_t a = strlen(path), b = strlen(suffix);
	char *s = malloc(a + b + 1);
	if (s != NULL) {
		memcpy(s, path, a);
		memcpy(s + a, suffix, b + 1);
	}
	return s;
}

/*
 * Map a decoded URL path onto a regular file under root (see api_int.h).
 * 0 with *fs_path (the file's real path, free()) and *content_type (static,
 * chosen by the name asked for: the URL's last segment, or index.html for
 * a directory); -EACCES for a refused path (bad text, outside root, hidden,
 * not a regular file); -ENOENT for no such file (root missing included);
 * -ENOMEM.  A C string cannot carry a NUL: the caller refuses "%00" while
 * decoding.  The file is checked, not opened: the caller opens *fs_path
 * (O_NOFOLLOW is a good idea) and so trusts root's owner not to swap its
 * directories in between.
 */
int api_static_resolve(const char *root, const char *url_path, char **fs_path, const char **content_type)
{
	*fs_path = NULL;
	*content_type = NULL;
	if (url_path == NULL || !url_path_ok(url_path) || strlen(url_path) >= PATH_MAX)
		return -EACCES;
	char *rroot = NULL, *cand = NULL, *real = NULL;
	int rc = resolve(root, &rroot);
	if (rc != 0)
		return rc;
	if ((cand = join(rroot, url_path)) == NULL) {
		rc = -ENOMEM;
		goto out;
	}
	if ((rc = resolve(cand, &real)) != 0)
		goto out;
	if (!under_root(rroot, real)) {
		rc = -EACCES;
		goto out;
	}
	struct stat st;
	if (stat(real, &st) != 0) {
		rc = -ENOENT;
		goto out;
	}
	const char *name = url_path;
	if (S_ISDIR(st.st_mode)) {
		char *dir = real;
		free(cand);
		cand = join(dir, "/index.html");
		free(dir);
		real = NULL;
		if (cand == NULL) {
			rc = -ENOMEM;
			goto out;
		}
		if ((rc = resolve(cand, &real)) != 0)
			goto out;
		if (!under_root(rroot, real)) {
			rc = -EACCES;
			goto out;
		}
		if (stat(real, &st) != 0) {
			rc = -ENOENT;
			goto out;
		}
		name = "index.html";
	} else if (url_path[strlen(url_path) - 1] == '/') {
		rc = -ENOENT; /* "/app.js/" names a directory that is a file */
		goto out;
	}
	if (!S_ISREG(st.st_mode)) {
		rc = -EACCES;
		goto out;
	}
	*fs_path = real;
	*content_type = content_type_of(name);
	real = NULL;
out:
	free(real);
	free(cand);
	free(rroot);
	return rc;
}
