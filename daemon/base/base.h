/*
 * base.h -- the bottom of htatd: levelled logging, allocation that cannot
 * fail, files and directories, and the one error convention of every layer
 * above it (daemon/queue, daemon/exec, api, daemon/htatd).
 *
 * Errors: a function that can fail returns 0 or a negative errno value
 * (-ENOENT, -EINVAL, ...; the queue adds its own negative Q_E* codes for
 * outcomes errno has no name for) and writes a one-line message into the
 * caller's buffer err of BASE_ERR_LEN bytes when err is not NULL.
 *
 * Nothing here knows about runs, HTTP or SQLite.  The only state is the
 * log level, set once by htatd's main before anything else runs.
 */
#ifndef HTAT_BASE_H
#define HTAT_BASE_H

#include <limits.h>
#include <stddef.h>
#include <stdint.h>
#include <sys/types.h>

#define BASE_ERR_LEN 256

/* ------------------------------------------------------------------------ */
/* base_log.c -- levelled logging to stderr                                  */
/* ------------------------------------------------------------------------ */

enum base_level { BASE_LOG_ERROR = 3, BASE_LOG_WARN = 4, BASE_LOG_INFO = 6, BASE_LOG_DEBUG = 7 };

/* Messages above level are dropped.  Under systemd (JOURNAL_STREAM set)
 * lines get "<N>" priority prefixes and no time stamp; otherwise an ISO
 * time and the level's name. */
void base_log_init(enum base_level level);
/* "error", "warn", "info", "debug": 0 and *out, or -EINVAL. */
int base_log_parse_level(const char *s, enum base_level *out);
void base_log(enum base_level level, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
#define base_log_error(...) base_log(BASE_LOG_ERROR, __VA_ARGS__)
#define base_log_warn(...) base_log(BASE_LOG_WARN, __VA_ARGS__)
#define base_log_info(...) base_log(BASE_LOG_INFO, __VA_ARGS__)
#define base_log_debug(...) base_log(BASE_LOG_DEBUG, __VA_ARGS__)
/* Log at error level with strerror(errno) appended (base_fatal) or not
 * (base_fatalx), and exit(1). */
void base_fatal(const char *fmt, ...) __attribute__((format(printf, 1, 2), noreturn));
void base_fatalx(const char *fmt, ...) __attribute__((format(printf, 1, 2), noreturn));

/* ------------------------------------------------------------------------ */
/* base_mem.c -- allocation                                                  */
/* ------------------------------------------------------------------------ */

/* Allocation for everything above base: never returns NULL (logs and
 * aborts on exhaustion or on a size that overflows); a size of 0 gives a
 * unique pointer of one byte, as calloc(1, 1) would. */
void *base_xmalloc(size_t n);
void *base_xcalloc(size_t n, size_t size);
void *base_xrealloc(void *p, size_t n);
char *base_xstrdup(const char *s);

/* ------------------------------------------------------------------------ */
/* base_fs.c -- directories and files                                        */
/* ------------------------------------------------------------------------ */

/* mkdir -p with mode for the directories it creates: 0 or -errno. */
int base_mkdir_p(const char *path, mode_t mode);
/* Remove dir and everything in it without following symbolic links (a
 * link is removed, never what it points to) or crossing into another file
 * system: 0, or -errno (-ENOENT when dir does not exist). */
int base_remove_dir(const char *dir);
/* The same off the caller's thread: dir is renamed at once to a hidden
 * sibling (".rm.NAME.PID.N", so that dir may be made again right away) and
 * removed by a detached thread, all signals blocked in it; a big file a
 * worker left (unlinking 200 MB takes 0.16 s) no longer holds htatd's event
 * loop.  Where the rename or the thread fails, removed here.  0, or -errno
 * of the rename or of base_remove_dir. */
int base_remove_dir_bg(const char *dir);
/* Write text to path (created 0600, truncated, no symlink followed): 0 or
 * -errno. */
int base_write_text(const char *path, const char *text);
/* Take the lock of path (created 0600): an fcntl write lock over the whole
 * file, held until *fd is closed or the process ends (never inherited by
 * a forked child), with the pid written into the file.  0 and *fd
 * (close-on-exec); -EBUSY when another process holds it (its pid in
 * *holder when known, else 0); -errno. */
int base_lock(const char *path, int *fd, long *holder);
/* "a" + "/" + "b" in a new string (base_xmalloc). */
char *base_join(const char *a, const char *b);

/* ------------------------------------------------------------------------ */
/* base_time.c -- clocks                                                     */
/* ------------------------------------------------------------------------ */

/* Milliseconds since the Unix epoch (the database's times). */
int64_t base_now_ms(void);
/* Seconds of the monotonic clock (timers, deadlines, the loop's clock). */
double base_mono_s(void);

#endif
