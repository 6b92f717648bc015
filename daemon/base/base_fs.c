/*
 * base_fs.c -- directories and files for htatd's layers: mkdir -p, writing
 * a small file, removing a run directory (here or in a thread of its own).
 *
 * Plain POSIX calls with -errno results; nothing here logs or allocates
 * beyond the call, but for the path a removing thread owns.
 */
#include <errno.h>
#include <fcntl.h>
#include <ftw.h>
#include <limits.h>
#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "base.h"

int base_mkdir_p(const char *path, mode_t mode)
{
	char p[PATH_MAX];
	size_t n = strlen(path);
	if (n == 0)
		return -EINVAL;
	if (n >= sizeof p)
		return -ENAMETOOLONG;
	memcpy(p, path, n + 1);
	for (char *q = p + 1;; q++) {
		if (*q != '/' && *q != '\0')
			continue;
		char c = *q;
		*q = '\0';
		if (mkdir(p, mode) != 0 && errno != EEXIST)
			return -errno;
		*q = c;
		if (c == '\0')
			break;
	}
	struct stat st;
	if (stat(p, &st) != 0)
		return -errno;
	return S_ISDIR(st.st_mode) ? 0 : -ENOTDIR;
}

int base_write_text(const char *path, const char *text)
{
	int fd = open(path, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC | O_NOFOLLOW, 0600);
	if (fd < 0)
		return -errno;
	size_t len = strlen(text), off = 0;
	int rc = 0;
	while (off < len) {
		ssize_t w = write(fd, text + off, len - off);
		if (w < 0 && errno == EINTR)
			continue;
		if (w <= 0) {
			rc = w < 0 ? -errno : -EIO;
			break;
		}
		off += (size_t)w;
	}
	if (close(fd) != 0 && rc == 0)
		rc = -errno;
	return rc;
}

char *base_join(const char *a, const char *b)
{
	size_t na = strlen(a), nb = strlen(b);
	char *s = base_xmalloc(na + nb + 2);
	memcpy(s, a, na);
	s[na] = '/';
	memcpy(s + na + 1, b, nb + 1);
	return s;
}

/* nftw callback: remove one entry, children before their directory.  An
 * unreadable directory is made readable and the walk asked to start over
 * (AGAIN); an entry already gone is fine. */
#define AGAIN (1 << 20)
static int remove_entry(const char *path, const struct stat *sb, int type, struct FTW *ftw)
{
	(void)sb;
	(void)ftw;
	if (type == FTW_DNR) {
		if (chmod(path, 0700) != 0)
			return errno ? errno : EIO;
		return AGAIN;
	}
	int rc = type == FTW_DP ? rmdir(path) : unlink(path);
	if (rc != 0 && errno != ENOENT)
		return errno ? errno : EIO;
	return 0;
}

int base_remove_dir(const char *dir)
{
	if (dir == NULL || dir[0] == '\0' || strcmp(dir, "/") == 0)
		return -EINVAL;
	for (int pass = 0; pass < 64; pass++) {
		int rc = nftw(dir, remove_entry, 16, FTW_DEPTH | FTW_PHYS | FTW_MOUNT);
		if (rc == 0)
			return 0;
		if (rc == -1)
			return errno ? -errno : -EIO;
		if (rc != AGAIN)
			return -rc;
	}
	return -ENOTEMPTY;
}

/* The removing thread of base_remove_dir_bg: it owns arg (the path). */
static void *remove_thread(void *arg)
{
	base_remove_dir(arg);
	free(arg);
	return NULL;
}

int base_remove_dir_bg(const char *dir)
{
	static unsigned long n;
	if (dir == NULL || dir[0] == '\0' || strcmp(dir, "/") == 0)
		return -EINVAL;
	const char *slash = strrchr(dir, '/');
	size_t head = slash ? (size_t)(slash - dir) + 1 : 0;
	char gone[PATH_MAX];
	int len = snprintf(gone, sizeof gone, "%.*s.rm.%s.%ld.%lu", (int)head, dir, dir + head, (long)getpid(), ++n);
	if (len < 0 || (size_t)len >= sizeof gone)
		return base_remove_dir(dir);
	if (rename(dir, gone) != 0)
		return errno == ENOENT ? -ENOENT : base_remove_dir(dir);
	char *path = strdup(gone);
	if (path == NULL)
		return base_remove_dir(gone);
	pthread_attr_t attr;
	sigset_t all, old;
	sigfillset(&all);
	int rc = pthread_attr_init(&attr);
	if (rc == 0) {
		pthread_attr_setdetachstate(&attr, PTHREAD_CREATE_DETACHED);
		/* the thread is born with every signal blocked: they stay the loop's */
		pthread_sigmask(SIG_SETMASK, &all, &old);
		pthread_t t;
		rc = pthread_create(&t, &attr, remove_thread, path);
		pthread_sigmask(SIG_SETMASK, &old, NULL);
		pthread_attr_destroy(&attr);
	}
	if (rc != 0) {
		rc = base_remove_dir(path);
		free(path);
		return rc;
	}
	return 0;
}

/* The lock of path (base.h). */
int base_lock(const char *path, int *fd, long *holder)
{
	if (holder)
		*holder = 0;
	int f = open(path, O_RDWR | O_CREAT | O_CLOEXEC | O_NOFOLLOW, 0600);
	if (f < 0)
		return -errno;
	struct flock l = {.l_type = F_WRLCK, .l_whence = SEEK_SET};
	if (fcntl(f, F_SETLK, &l) != 0) {
		int e = errno;
		if (e == EAGAIN || e == EACCES) {
			if (holder && fcntl(f, F_GETLK, &l) == 0 && l.l_type != F_UNLCK)
				*holder = (long)l.l_pid;
			e = EBUSY;
		}
		close(f);
		return -e;
	}
	char pid[32];
	int n = snprintf(pid, sizeof pid, "%ld\n", (long)getpid());
	if (ftruncate(f, 0) != 0 || pwrite(f, pid, (size_t)n, 0) != n) {
		int e = errno;
		close(f);
		return -e;
	}
	*fd = f;
	return 0;
}
