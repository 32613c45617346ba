#pragma once
typedef struct perf_stub *perf_counter_t;
enum perf_counter_type { PC_COUNT, PC_ELAPSED, PC_INTERVAL };
perf_counter_t perf_alloc(perf_counter_type type, const char *name);
void perf_free(perf_counter_t);
void perf_begin(perf_counter_t);
void perf_end(perf_counter_t);
void perf_count(perf_counter_t);
void perf_print_counter(perf_counter_t);
