/*
 * htd_backup.c -- backups and restores of htatd's database: the online
 * backup asked through the API (started by a hook, stepped a few pages at
 * a time from the event loop so that serving and simulating go on), the
 * command-line --backup (a read-only copy while another htatd serves) and
 * --restore (checked first, refused while an htatd holds the state
 * directory's lock, then one rename), and that lock.
 *
 * The copying and checking are the queue's (q_backup.c); nothing here
 * touches SQLite directly or blocks the loop for more than one step.
 */
#include <dirent.h>
#include <errno.h>
#include <inttypes.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "htd.h"
#include "q.h"

#define BACKUP_PAGES 256 /* pages per step of the loop: 1 MiB of 4 KiB pages */

/* "htatd-20260101T120000.123Z.db" for the time now (UTC). */
static void backup_name(char *buf, size_t n)
{
	struct timespec ts;
	clock_gettime(CLOCK_REALTIME, &ts);
	struct tm tm;
	gmtime_r(&ts.tv_sec, &tm);
	char t[32];
	strftime(t, sizeof t, "%Y%m%dT%H%M%S", &tm);
	snprintf(buf, n, "htatd-%s.%03ldZ.db", t, ts.tv_nsec / 1000000);
}

static int is_dir(const char *path)
{
	struct stat sb;
	return stat(path, &sb) == 0 && S_ISDIR(sb.st_mode);
}

/* A backup's partial copy is written for seconds, not untouched for this
 * long: one older is a killed backup's. */
#define STALE_TMP_S 600

/* Remove what killed backups left in dir: "*.db.tmp" and
 * "*.db.tmp-journal" untouched for STALE_TMP_S (a backup running beside
 * writes its own all the time).  How many. */
static int sweep_stale(const char *dir)
{
	DIR *d = opendir(dir);
	if (!d)
		return 0;
	int n = 0;
	time_t now = time(NULL);
	struct dirent *e;
	while ((e = readdir(d)) != NULL) {
		size_t l = strlen(e->d_name);
		int tmp = l > 7 && strcmp(e->d_name + l - 7, ".db.tmp") == 0;
		int jrn = l > 15 && strcmp(e->d_name + l - 15, ".db.tmp-journal") == 0;
		char path[PATH_MAX];
		struct stat sb;
		if ((!tmp && !jrn) || snprintf(path, sizeof path, "%s/%s", dir, e->d_name) >= (int)sizeof path ||
		    lstat(path, &sb) != 0 || !S_ISREG(sb.st_mode) || now - sb.st_mtime < STALE_TMP_S)
			continue;
		if (unlink(path) == 0) {
			base_log_info("backup: removed %s, left by a backup that did not finish", path);
			n++;
		}
	}
	closedir(d);
	return n;
}

int htd_lock_state(const char *dir, int *fd)
{
	char path[PATH_MAX + 16];
	long holder = 0;
	snprintf(path, sizeof path, "%s/htatd.lock", dir);
	int rc = base_lock(path, fd, &holder);
	if (rc == -EBUSY) {
		base_log_error("state directory %s is in use by another htatd (pid %ld): stop it first", dir, holder);
		return 1;
	}
	if (rc != 0) {
		base_log_error("state directory %s: lock %s: %s", dir, path, strerror(-rc));
		return 1;
	}
	return 0;
}

int htd_backup_cli(const struct htd_config *c, const char *file)
{
	char db[PATH_MAX + 16], out[PATH_MAX + 80], err[BASE_ERR_LEN] = "";
	snprintf(db, sizeof db, "%s/htatd.db", c->state_dir);
	if (is_dir(file)) {
		char name[64];
		backup_name(name, sizeof name);
		snprintf(out, sizeof out, "%s/%s", file, name);
		sweep_stale(file);
	} else {
		snprintf(out, sizeof out, "%s", file);
	}
	if (q_backup_file(db, out, err) != 0) {
		base_log_error("backup of %s: %s", db, err);
		return 1;
	}
	int v = 0;
	if (q_check_file(out, &v, err) != 0) {
		base_log_error("backup %s: %s", out, err);
		unlink(out);
		return 1;
	}
	base_log_info("backup of %s written to %s (schema version %d, integrity_check ok)", db, out, v);
	return 0;
}

int htd_restore_cli(const struct htd_config *c, const char *file)
{
	char db[PATH_MAX + 16], err[BASE_ERR_LEN] = "", kept[PATH_MAX + 32] = "";
	int v = 0, fd = -1;
	/* check before anything, so that a bad file changes nothing */
	if (q_check_file(file, &v, err) != 0) {
		base_log_error("restore: %s: nothing was changed", err);
		return 1;
	}
	if (base_mkdir_p(c->state_dir, 0750) != 0) {
		base_log_error("state directory %s: %s", c->state_dir, strerror(errno));
		return 1;
	}
	if (htd_lock_state(c->state_dir, &fd) != 0)
		return 1;
	snprintf(db, sizeof db, "%s/htatd.db", c->state_dir);
	int rc = q_restore_file(file, db, kept, sizeof kept, err);
	close(fd);
	if (rc != 0) {
		base_log_error("restore of %s into %s: %s", file, db, err);
		return 1;
	}
	base_log_info("restored %s into %s (schema version %d)%s%s", file, db, v, *kept ? "; the old database is " : "",
		     kept);
	return 0;
}

int htd_backup_begin(struct htd_state *st, char *err)
{
	struct htd_backup *k = &st->backup;
	if (k->b)
		return -EBUSY;
	char dir[PATH_MAX];
	if (st->cfg.backup_dir[0])
		snprintf(dir, sizeof dir, "%s", st->cfg.backup_dir);
	else
		snprintf(dir, sizeof dir, "%.4000s/backups", st->cfg.state_dir);
	int rc = base_mkdir_p(dir, 0750);
	if (rc != 0) {
		snprintf(err, BASE_ERR_LEN, "backup_dir %s: %s", dir, strerror(-rc));
		return rc;
	}
	sweep_stale(dir);
	memset(k, 0, sizeof *k);
	backup_name(k->file, sizeof k->file);
	snprintf(k->path, sizeof k->path, "%.4000s/%s", dir, k->file);
	if (!(k->b = q_backup_start(st->q, k->path, err)))
		return -EIO;
	snprintf(k->state, sizeof k->state, "running");
	k->started_ms = base_now_ms();
	base_log_info("backup: writing %s", k->path);
	return 0;
}

void htd_backup_step(struct htd_state *st)
{
	struct htd_backup *k = &st->backup;
	if (!k->b)
		return;
	int rc = q_backup_step(k->b, BACKUP_PAGES, &k->left, &k->total, k->error);
	if (rc == 1)
		return;
	q_backup_free(k->b);
	k->b = NULL;
	k->finished_ms = base_now_ms();
	if (rc == 0) {
		k->left = 0;
		snprintf(k->state, sizeof k->state, "done");
		base_log_info("backup: %s done (%d pages in %.1f s)", k->path, k->total,
			     (double)(k->finished_ms - k->started_ms) / 1000);
	} else {
		snprintf(k->state, sizeof k->state, "failed");
		base_log_error("backup: %s failed: %s", k->path, k->error);
	}
}

json_t *htd_backup_status(struct htd_state *st)
{
	struct htd_backup *k = &st->backup;
	if (!k->state[0])
		return json_pack("{s:s}", "state", "none");
	json_t *j = json_pack("{s:s, s:s, s:s, s:i, s:i, s:I}", "state", k->state, "file", k->file, "path", k->path,
			      "pages_total", k->total, "pages_left", k->left, "started_at_ms",
			      (json_int_t)k->started_ms);
	json_object_set_new(j, "finished_at_ms", k->finished_ms ? json_integer(k->finished_ms) : json_null());
	json_object_set_new(j, "error", k->error[0] ? json_string(k->error) : json_null());
	return j;
}
