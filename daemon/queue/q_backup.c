/*
 * q_backup.c -- copies of the queue's database with SQLite's online backup
 * API: stepped a few pages at a time on htatd's own connection (so that
 * htatd's writes in between never restart it and the copy is consistent
 * as of its end), in one go from a read-only connection (htatd --backup,
 * while another htatd serves the file), the checks of a file before a
 * restore, and the restore itself (a new file renamed over the old one).
 *
 * A copy is written to "<path>.tmp" (0600) and renamed to path only when
 * whole, as one file in rollback-journal mode (no -wal beside it), its
 * SHA-256 in "<path>.sha256" beside it, checked before a restore.  Nothing here
 * takes the state directory's lock, logs, or knows about HTTP: htatd.c
 * and htd_backup.c decide when; this file only copies and checks.
 */
#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <gnutls/crypto.h>
#include <gnutls/gnutls.h>
#include <sqlite3.h>

#include "q_int.h"

struct q_backup {
	sqlite3 *dst;         /* the copy being written */
	sqlite3_backup *b;    /* NULL once finished */
	char path[PATH_MAX];  /* where it goes when whole */
	char tmp[PATH_MAX + 8];
};

static int sq_error(sqlite3 *db, int rc, const char *what, char *err)
{
	int base = rc & 0xff;
	int code = base == SQLITE_FULL ? Q_EFULL : base == SQLITE_READONLY || base == SQLITE_CANTOPEN ? Q_EREADONLY
										    : Q_ESQL;
	return q__error(err, code, "%s: %s", what, db ? sqlite3_errmsg(db) : sqlite3_errstr(rc));
}

/* fsync path (a file or a directory): 0 or -errno. */
static int sync_path(const char *path)
{
	int fd = open(path, O_RDONLY | O_CLOEXEC);
	if (fd < 0)
		return -errno;
	int rc = fsync(fd) == 0 ? 0 : -errno;
	close(fd);
	return rc;
}

static void dir_of(const char *path, char *dir, size_t n)
{
	const char *slash = strrchr(path, '/');
	if (!slash)
		snprintf(dir, n, ".");
	else if (slash == path)
		snprintf(dir, n, "/");
	else
		snprintf(dir, n, "%.*s", (int)(slash - path), path);
}

/* The SHA-256 of the file at path in 64 hex digits into hex[65]: 0 or -errno. */
static int file_sha256(const char *path, char hex[65])
{
	int fd = open(path, O_RDONLY | O_CLOEXEC);
	if (fd < 0)
		return -errno;
	gnutls_hash_hd_t h;
	if (gnutls_hash_init(&h, GNUTLS_DIG_SHA256) != 0) {
		close(fd);
		return -ENOMEM;
	}
	static char buf[1 << 16];
	ssize_t n;
	while ((n = read(fd, buf, sizeof buf)) > 0)
		gnutls_hash(h, buf, (size_t)n);
	int rc = n < 0 ? -errno : 0;
	close(fd);
	unsigned char d[32];
	gnutls_hash_deinit(h, d);
	for (int i = 0; i < 32; i++)
		snprintf(hex + 2 * i, 3, "%02x", d[i]);
	return rc;
}

/* Write "HEX  NAME\n" (sha256sum -c reads it) to path.sha256 for the copy
 * at tmp that becomes path: PRAGMA integrity_check does not see bytes
 * changed inside a row (a series then holds NaN), the checksum does. */
static int write_checksum(const char *tmp, const char *path, char *err)
{
	char hex[65], side[PATH_MAX + 16], sidetmp[PATH_MAX + 24], line[PATH_MAX + 80];
	int rc = file_sha256(tmp, hex);
	if (rc != 0)
		return q__error(err, Q_ESQL, "%s: %s", tmp, strerror(-rc));
	const char *base = strrchr(path, '/');
	snprintf(side, sizeof side, "%s.sha256", path);
	snprintf(sidetmp, sizeof sidetmp, "%s.tmp", side);
	snprintf(line, sizeof line, "%s  %s\n", hex, base ? base + 1 : path);
	int fd = open(sidetmp, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC | O_NOFOLLOW, 0600);
	size_t len = strlen(line);
	if (fd < 0 || write(fd, line, len) != (ssize_t)len || fsync(fd) != 0 || close(fd) != 0 ||
	    rename(sidetmp, side) != 0) {
		rc = q__error(err, Q_ESQL, "%s: %s", side, strerror(errno));
		unlink(sidetmp);
		return rc;
	}
	return 0;
}

/* 0 when the file at path has the SHA-256 of path.sha256 (or there is
 * none: a backup of an older htatd, *checked = 0), else Q_EINVAL. */
static int verify_checksum(const char *path, int *checked, char *err)
{
	char side[PATH_MAX + 16], want[65] = "", hex[65];
	snprintf(side, sizeof side, "%s.sha256", path);
	*checked = 0;
	FILE *f = fopen(side, "r");
	if (!f)
		return 0;
	int got = fscanf(f, "%64[0-9a-f]", want);
	fclose(f);
	if (got != 1 || strlen(want) != 64)
		return q__error(err, Q_EINVAL, "%s: not a SHA-256 line (\"HEX  NAME\")", side);
	int rc = file_sha256(path, hex);
	if (rc != 0)
		return q__error(err, Q_EINVAL, "%s: %s", path, strerror(-rc));
	if (strcmp(hex, want) != 0)
		return q__error(err, Q_EINVAL,
		                "%s: its SHA-256 is not the one written with the backup (%s): the file "
		                "changed since it was written",
		                path, side);
	*checked = 1;
	return 0;
}

/* The whole copy in tmp: one file without a WAL, synced, its checksum
 * beside when sum (a backup, not a restore's copy), renamed to path. */
static int seal(sqlite3 **dst, const char *tmp, const char *path, int sum, char *err)
{
	char *msg = NULL;
	int rc = sqlite3_exec(*dst, "PRAGMA journal_mode = DELETE", NULL, NULL, &msg);
	sqlite3_free(msg);
	if (rc != SQLITE_OK)
		return sq_error(*dst, rc, tmp, err);
	rc = sqlite3_close(*dst);
	*dst = NULL;
	if (rc != SQLITE_OK)
		return q__error(err, Q_ESQL, "%s: cannot close the copy", tmp);
	char dir[PATH_MAX];
	dir_of(path, dir, sizeof dir);
	if (sum && (rc = write_checksum(tmp, path, err)) != 0)
		return rc;
	if (sync_path(tmp) != 0 || rename(tmp, path) != 0 || sync_path(dir) != 0)
		return q__error(err, Q_ESQL, "%s: %s", path, strerror(errno));
	return 0;
}

static int open_dst(const char *path, char *tmp, size_t tmplen, sqlite3 **dst, char *err)
{
	snprintf(tmp, tmplen, "%s.tmp", path);
	unlink(tmp);
	char journal[PATH_MAX + 24];
	snprintf(journal, sizeof journal, "%s-journal", tmp);
	unlink(journal);                /* an earlier copy's, killed: not this one's */
	int prc = q__private_file(tmp); /* a copy is as private as the database */
	if (prc != 0) {
		*dst = NULL;
		return q__error(err, Q_ESQL, "%s: %s", tmp, strerror(-prc));
	}
	int rc = sqlite3_open_v2(tmp, dst, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, NULL);
	if (rc != SQLITE_OK) {
		rc = sq_error(*dst, rc, tmp, err);
		sqlite3_close(*dst);
		*dst = NULL;
	}
	return rc;
}

/* Start an online backup of q into path (q.h). */
struct q_backup *q_backup_start(struct q_db *q, const char *path, char *err)
{
	struct q_backup *b = q__xcalloc(1, sizeof *b);
	snprintf(b->path, sizeof b->path, "%s", path);
	if (open_dst(path, b->tmp, sizeof b->tmp, &b->dst, err) != SQLITE_OK) {
		free(b);
		return NULL;
	}
	b->b = sqlite3_backup_init(b->dst, "main", q__handle(q), "main");
	if (!b->b) {
		sq_error(b->dst, sqlite3_errcode(b->dst), b->tmp, err);
		q_backup_free(b);
		return NULL;
	}
	return b;
}

/* Copy up to pages pages (q.h): 1 while more is left, 0 when the file is
 * whole at its path, Q_E* (the partial copy removed). */
int q_backup_step(struct q_backup *b, int pages, int *left, int *total, char *err)
{
	if (!b->b)
		return 0;
	int rc = sqlite3_backup_step(b->b, pages);
	if (left)
		*left = sqlite3_backup_remaining(b->b);
	if (total)
		*total = sqlite3_backup_pagecount(b->b);
	if (rc == SQLITE_OK || rc == SQLITE_BUSY || rc == SQLITE_LOCKED)
		return 1;
	int frc = sqlite3_backup_finish(b->b);
	b->b = NULL;
	if (rc != SQLITE_DONE || frc != SQLITE_OK) {
		sq_error(b->dst, rc != SQLITE_DONE ? rc : frc, b->tmp, err);
		sqlite3_close(b->dst);
		b->dst = NULL;
		unlink(b->tmp);
		return Q_ESQL;
	}
	int src = seal(&b->dst, b->tmp, b->path, 1, err);
	if (src < 0)
		unlink(b->tmp);
	return src < 0 ? src : 0;
}

/* Abandon (an unfinished copy is removed) and free; NULL is a no-op. */
void q_backup_free(struct q_backup *b)
{
	if (!b)
		return;
	if (b->b)
		sqlite3_backup_finish(b->b);
	if (b->dst) {
		sqlite3_close(b->dst);
		unlink(b->tmp);
	}
	free(b);
}

/* Copy the database file src (opened read-only: its writer may go on)
 * into path, in one go. */
static int copy_file(const char *src_path, const char *path, int sum, char *err)
{
	sqlite3 *src = NULL, *dst = NULL;
	char tmp[PATH_MAX + 8];
	int rc = sqlite3_open_v2(src_path, &src, SQLITE_OPEN_READONLY, NULL);
	if (rc != SQLITE_OK) {
		rc = sq_error(src, rc, src_path, err);
		sqlite3_close(src);
		return rc;
	}
	sqlite3_busy_timeout(src, 5000);
	if ((rc = open_dst(path, tmp, sizeof tmp, &dst, err)) != SQLITE_OK) {
		sqlite3_close(src);
		return rc;
	}
	sqlite3_backup *b = sqlite3_backup_init(dst, "main", src, "main");
	int brc = b ? sqlite3_backup_step(b, -1) : sqlite3_errcode(dst);
	int frc = b ? sqlite3_backup_finish(b) : SQLITE_OK;
	if (brc != SQLITE_DONE || frc != SQLITE_OK)
		rc = sq_error(dst, brc != SQLITE_DONE ? brc : frc, src_path, err);
	else
		rc = seal(&dst, tmp, path, sum, err);
	sqlite3_close(dst);
	sqlite3_close(src);
	if (rc != 0)
		unlink(tmp);
	return rc;
}

/* Back up the database at db_path into path (q.h). */
int q_backup_file(const char *db_path, const char *path, char *err)
{
	if (access(db_path, R_OK) != 0)
		return q__error(err, Q_ENOTFOUND, "%s: %s", db_path, strerror(errno));
	return copy_file(db_path, path, 1, err);
}

/* One text value of sql on db into buf. */
static int one_text(sqlite3 *db, const char *sql, char *buf, size_t n)
{
	sqlite3_stmt *s = NULL;
	int rc = sqlite3_prepare_v2(db, sql, -1, &s, NULL);
	if (rc == SQLITE_OK && (rc = sqlite3_step(s)) == SQLITE_ROW) {
		const char *t = (const char *)sqlite3_column_text(s, 0);
		snprintf(buf, n, "%s", t ? t : "");
		rc = SQLITE_OK;
	}
	sqlite3_finalize(s);
	return rc;
}

/* Check the database file at path (q.h). */
int q_check_file(const char *path, int *version, char *err)
{
	static const char *const tables[] = {"runs", "results", "series", "batches", "changes", "idempotency"};
	if (access(path, R_OK) != 0)
		return q__error(err, Q_ENOTFOUND, "%s: %s", path, strerror(errno));
	/* a copy a killed backup left has its hot journal beside: it is not
	 * whole (opening it read-only said "attempt to write a readonly database") */
	char journal[PATH_MAX + 16];
	snprintf(journal, sizeof journal, "%s-journal", path);
	if (access(journal, F_OK) == 0)
		return q__error(err, Q_EINVAL,
		                "%s: an unfinished copy (%s beside it, left by a backup that did not "
		                "finish): not a backup",
		                path, journal);
	/* bytes changed inside a row pass integrity_check: the backup's SHA-256 */
	int checked = 0; /* a backup of an older htatd has no checksum to verify */
	int vrc = verify_checksum(path, &checked, err);
	if (vrc != 0)
		return vrc;
	(void)checked;
	sqlite3 *db = NULL;
	char uri[PATH_MAX + 32], buf[256];
	snprintf(uri, sizeof uri, "file:%s?mode=ro", path);
	int rc = sqlite3_open_v2(uri, &db, SQLITE_OPEN_READONLY | SQLITE_OPEN_URI, NULL);
	if (rc != SQLITE_OK) {
		rc = q__error(err, Q_EINVAL, "%s: not an SQLite database (%s)", path, sqlite3_errstr(rc));
		goto out;
	}
	if (one_text(db, "PRAGMA integrity_check", buf, sizeof buf) != SQLITE_OK || strcmp(buf, "ok") != 0) {
		rc = q__error(err, Q_EINVAL, "%s: PRAGMA integrity_check fails: %s", path,
		              *buf ? buf : sqlite3_errmsg(db));
		goto out;
	}
	one_text(db, "PRAGMA user_version", buf, sizeof buf);
	int v = atoi(buf);
	if (v < 1 || v > q__n_migrations) {
		rc = q__error(err, v > q__n_migrations ? Q_ENEWER : Q_EINVAL,
		              "%s: schema version %d is not one of this htatd's 1 to %d", path, v, q__n_migrations);
		goto out;
	}
	for (size_t i = 0; i < sizeof tables / sizeof tables[0]; i++) {
		char sql[128];
		snprintf(sql, sizeof sql, "SELECT count(*) FROM sqlite_schema WHERE type = 'table' AND name = '%s'",
		         tables[i]);
		if (one_text(db, sql, buf, sizeof buf) != SQLITE_OK || strcmp(buf, "1") != 0) {
			rc = q__error(err, Q_EINVAL, "%s: no table %s: not an htatd database", path, tables[i]);
			goto out;
		}
	}
	if (version)
		*version = v;
	rc = 0;
out:
	sqlite3_close(db);
	return rc;
}

/* Fold db_path's WAL into it, so that the file alone is the database. */
static int checkpoint(const char *db_path, char *err)
{
	sqlite3 *db = NULL;
	int rc = sqlite3_open_v2(db_path, &db, SQLITE_OPEN_READWRITE, NULL);
	char *msg = NULL;
	if (rc == SQLITE_OK)
		rc = sqlite3_exec(db, "PRAGMA wal_checkpoint(TRUNCATE)", NULL, NULL, &msg);
	sqlite3_free(msg);
	if (rc != SQLITE_OK)
		rc = sq_error(db, rc, db_path, err);
	sqlite3_close(db);
	return rc;
}

/* Replace the database at db_path by the file src (q.h). */
int q_restore_file(const char *src, const char *db_path, char *kept, size_t keptlen, char *err)
{
	int rc = q_check_file(src, NULL, err);
	if (rc < 0)
		return rc;
	char tmp[PATH_MAX + 16], side[PATH_MAX + 8];
	snprintf(tmp, sizeof tmp, "%s.restore", db_path);
	/* the new file beside the old one first: nothing is replaced yet */
	if ((rc = copy_file(src, tmp, 0, err)) != 0 || (rc = q_check_file(tmp, NULL, err)) != 0) {
		unlink(tmp);
		return rc;
	}
	if (kept && keptlen)
		kept[0] = '\0';
	if (access(db_path, F_OK) == 0) {
		if ((rc = checkpoint(db_path, err)) != 0) {
			unlink(tmp);
			return rc;
		}
		/* the old database stays beside, as <db>.pre-restore */
		char old[PATH_MAX + 16];
		snprintf(old, sizeof old, "%s.pre-restore", db_path);
		unlink(old);
		if (link(db_path, old) == 0 && kept)
			snprintf(kept, keptlen, "%s", old);
	}
	if (rename(tmp, db_path) != 0) {
		rc = q__error(err, Q_ESQL, "%s: %s", db_path, strerror(errno));
		unlink(tmp);
		return rc;
	}
	/* the old file's WAL and index must never be read with the new one */
	snprintf(side, sizeof side, "%s-wal", db_path);
	unlink(side);
	snprintf(side, sizeof side, "%s-shm", db_path);
	unlink(side);
	char dir[PATH_MAX];
	dir_of(db_path, dir, sizeof dir);
	sync_path(dir);
	return 0;
}
