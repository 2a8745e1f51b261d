/*
 * A co-simulation host with no Python in it: runs an SSP archive through OSP libcosim's
 * C library (libcosimc, the shared library inside the libcosimpy wheel) with libcosim's
 * own SSP loader, and prints the observed values after every step as CSV.
 *
 *     ssp_host FILE.ssp N_STEPS SLAVE VR [SLAVE VR ...]
 *
 * prints a header "time,SLAVE:VR,..." and one row per step: the time (s) and the last
 * values of the given Real variables (slave instance name, value reference).
 * Exit status 0 after N_STEPS steps, 1 on bad usage, 2 when loading fails, 3 when a step
 * fails (the rows so far are printed; libcosim's last error goes to stderr).
 *
 * The wheel ships the library without its header: the few declarations used here are
 * those of libcosimc's public C API (cosim.h), written out below.
 */
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct cosim_execution_s cosim_execution;
typedef struct cosim_observer_s cosim_observer;
typedef int64_t cosim_time_point; /* nanoseconds */
typedef int cosim_slave_index;
typedef uint32_t cosim_value_reference;

#define SLAVE_NAME_MAX_SIZE 1024
typedef struct {
    char name[SLAVE_NAME_MAX_SIZE];
    cosim_slave_index index;
} cosim_slave_info;

typedef struct {
    cosim_time_point current_time;
    int state;
    int error_code;
    double real_time_factor;
    double rolling_average_real_time_factor;
    double real_time_factor_target;
    int is_real_time_simulation;
    int steps_to_monitor;
} cosim_execution_status;

enum { COSIM_LOG_ERROR = 4 };

int cosim_log_setup_simple_console_logging(void);
void cosim_log_set_output_level(int level);
const char* cosim_last_error_message(void);
cosim_execution* cosim_ssp_execution_create(const char* ssp, bool start_time_defined,
                                            cosim_time_point start_time);
int cosim_execution_destroy(cosim_execution* execution);
int cosim_execution_get_num_slaves(cosim_execution* execution);
int cosim_execution_get_slave_infos(cosim_execution* execution, cosim_slave_info infos[],
                                    size_t num_infos);
int cosim_execution_add_observer(cosim_execution* execution, cosim_observer* observer);
int cosim_execution_step(cosim_execution* execution, int64_t num_steps);
int cosim_execution_get_status(cosim_execution* execution, cosim_execution_status* status);
cosim_observer* cosim_last_value_observer_create(void);
int cosim_observer_destroy(cosim_observer* observer);
int cosim_observer_slave_get_real(cosim_observer* observer, cosim_slave_index slave,
                                  const cosim_value_reference variables[], size_t nv,
                                  double values[]);

int main(int argc, char** argv)
{
    if (argc < 5 || (argc - 3) % 2 != 0) {
        fprintf(stderr, "usage: %s FILE.ssp N_STEPS SLAVE VR [SLAVE VR ...]\n", argv[0]);
        return 1;
    }
    const long n_steps = strtol(argv[2], NULL, 10);
    const int n_vars = (argc - 3) / 2;

    cosim_log_setup_simple_console_logging();
    cosim_log_set_output_level(COSIM_LOG_ERROR);
    cosim_execution* execution = cosim_ssp_execution_create(argv[1], false, 0);
    if (!execution) {
        fprintf(stderr, "loading %s failed: %s\n", argv[1], cosim_last_error_message());
        return 2;
    }
    const int n_slaves = cosim_execution_get_num_slaves(execution);
    cosim_slave_info* infos = calloc((size_t)n_slaves, sizeof *infos);
    cosim_execution_get_slave_infos(execution, infos, (size_t)n_slaves);

    cosim_slave_index* slave = calloc((size_t)n_vars, sizeof *slave);
    cosim_value_reference* vr = calloc((size_t)n_vars, sizeof *vr);
    printf("time");
    for (int i = 0; i < n_vars; ++i) {
        const char* name = argv[3 + 2 * i];
        slave[i] = -1;
        for (int s = 0; s < n_slaves; ++s) {
            if (strcmp(infos[s].name, name) == 0) slave[i] = infos[s].index;
        }
        if (slave[i] < 0) {
            fprintf(stderr, "the SSP has no component named %s\n", name);
            return 2;
        }
        vr[i] = (cosim_value_reference)strtoul(argv[4 + 2 * i], NULL, 10);
        printf(",%s:%u", name, vr[i]);
    }
    printf("\n");

    cosim_observer* observer = cosim_last_value_observer_create();
    cosim_execution_add_observer(execution, observer);
    int status = 0;
    for (long k = 0; k < n_steps; ++k) {
        if (cosim_execution_step(execution, 1) != 0) {
            fprintf(stderr, "step %ld failed: %s\n", k + 1, cosim_last_error_message());
            status = 3;
            break;
        }
        cosim_execution_status st;
        cosim_execution_get_status(execution, &st);
        printf("%.17g", (double)st.current_time * 1e-9);
        for (int i = 0; i < n_vars; ++i) {
            double value = 0.0;
            cosim_observer_slave_get_real(observer, slave[i], &vr[i], 1, &value);
            printf(",%.17g", value);
        }
        printf("\n");
    }
    fflush(stdout);
    cosim_execution_destroy(execution);
    cosim_observer_destroy(observer);
    free(infos);
    free(slave);
    free(vr);
    return status;
}
