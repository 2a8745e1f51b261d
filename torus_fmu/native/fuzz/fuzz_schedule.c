/* libFuzzer target: the SteeringController's gain schedule parser (schedule.c) over any
 * text. Properties: no sanitizer report or leak; no allocation beyond what the text can
 * hold (libFuzzer's -malloc_limit_mb catches one); a parsed schedule has increasing grids. */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "schedule.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    char *text = malloc(size + 1);
    if (!text) return 0;
    memcpy(text, data, size);
    text[size] = 0;
    ModelCache c;
    memset(&c, 0, sizeof c);
    if (schedule_parse(&c, text, size, "fuzz")) {
        for (int i = 0; i + 1 < c.n_phi; i++)
            if (!(c.phi_grid[i + 1] > c.phi_grid[i])) abort();
    }
    free(c.block);
    free(text);
    return 0;
}
