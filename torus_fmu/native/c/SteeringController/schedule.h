/* SteeringController: the gain schedule file resources/gain_schedule.txt (schedule.c). */
#ifndef SCHEDULE_H
#define SCHEDULE_H

#include <stddef.h>

#include "model.h"

/* the first word of the file: the schedule format (control_law.SCHEDULE_FORMAT; a test ties
 * the two), so that a file of another format is refused, not misread */
#define SCHEDULE_FORMAT "torus_fmu.gain_schedule/1"

/* the largest schedule file read (bytes): the packaged one has about 230 kB */
#define SCHEDULE_MAX_BYTES (16L << 20)

/* read <dir>/gain_schedule.txt into the cache: 1, or 0 with the reason in c->msg. The
 * file must be a regular file of at most SCHEDULE_MAX_BYTES (checked before it is read,
 * without blocking on a FIFO or a device); every file operation is checked. */
int schedule_load(ModelCache *c, const char *dir);
/* parse the schedule text (text[size] == 0) into the cache: 1, or 0 with c->msg; the
 * counts are checked against the text's size before anything is allocated */
int schedule_parse(ModelCache *c, const char *text, size_t size, const char *name);

#endif
