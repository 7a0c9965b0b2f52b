/*
 * fmi2_support.h -- what every native iqv-cosim FMU needs around the FMI 2.0 C API: the life-cycle
 * modes with their checks, logging through the host's callback (errors and warnings always, info
 * only when logging is on), memory through the host's allocator, and the FMU-state (get/set/
 * serialize) functions over one plain-data struct.
 *
 * Used by plant_fmu/native/plant.c (the vessel plant) and interop/thruster/thruster.c (the thruster).
 * A model's instance struct starts with an FmuBase and keeps everything that is FMU state in one
 * plain-data member (no pointers), so that a state snapshot is a copy of that member.
 */
#ifndef IQV_FMI2_SUPPORT_H
#define IQV_FMI2_SUPPORT_H

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

/* Life-cycle modes of FMI 2.0 (sec. 3.2.3 for Model Exchange, 4.2.4 for Co-Simulation). */
typedef enum {
    MODE_INSTANTIATED,
    MODE_INITIALIZATION,
    MODE_STEP,            /* Co-Simulation: slave initialised, stepping */
    MODE_EVENT,           /* Model Exchange: Event Mode */
    MODE_CONTINUOUS,      /* Model Exchange: Continuous-Time Mode */
    MODE_TERMINATED,
    MODE_ERROR
} Mode;

static const char *const MODE_NAME[] = {"instantiated", "initialization mode", "step mode", "event mode",
                                        "continuous-time mode", "terminated", "error"};

#define IN(m) (1u << (m))
#define ANY_MODE 0x7Fu
#define RUNNING (IN(MODE_STEP) | IN(MODE_EVENT) | IN(MODE_CONTINUOUS))

enum { LOG_ALL = 0, LOG_WARNING = 1, LOG_ERROR = 2, NUM_LOG_CATEGORIES = 3 };
static const char *const LOG_CATEGORY[NUM_LOG_CATEGORIES] = {"logAll", "logStatusWarning", "logStatusError"};

typedef struct {
    char *instance_name;
    fmi2CallbackFunctions cb;
    fmi2Type type;
    int logging_on;
    int log_enabled[NUM_LOG_CATEGORIES];
} FmuBase;

/* Log through the host's callback under the category name `category` (no filter: the caller decides). */
static void vlog_named(const FmuBase *b, fmi2Status status, const char *category, const char *fmt, va_list ap)
{
    char raw[1024];
    char escaped[2 * sizeof raw];
    size_t i, j;

    if (b == NULL || b->cb.logger == NULL) return;
    vsnprintf(raw, sizeof raw, fmt, ap);
    /* the logger's message is itself a printf format (FMI 2.0 sec. 2.1.5): escape '%' */
    for (i = 0, j = 0; raw[i] != '\0' && j + 2 < sizeof escaped; i++) {
        escaped[j++] = raw[i];
        if (raw[i] == '%') escaped[j++] = '%';
    }
    escaped[j] = '\0';
    b->cb.logger(b->cb.componentEnvironment, b->instance_name, status, category, escaped);
}

static void vlog_message(const FmuBase *b, fmi2Status status, int category, const char *fmt, va_list ap)
{
    if (b == NULL || (status == fmi2OK && !(b->logging_on && b->log_enabled[category]))) return;
    vlog_named(b, status, LOG_CATEGORY[category], fmt, ap);
}

static void log_info(const FmuBase *b, const char *fmt, ...) __attribute__((format(printf, 2, 3), unused));
static void log_info(const FmuBase *b, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog_message(b, fmi2OK, LOG_ALL, fmt, ap);
    va_end(ap);
}

static void log_warning(const FmuBase *b, const char *fmt, ...) __attribute__((format(printf, 2, 3), unused));
static void log_warning(const FmuBase *b, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog_message(b, fmi2Warning, LOG_WARNING, fmt, ap);
    va_end(ap);
}

/* Log an error with the given status and return that status (the caller decides about the mode). */
static fmi2Status report(const FmuBase *b, fmi2Status status, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));
static fmi2Status report(const FmuBase *b, fmi2Status status, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog_message(b, status, LOG_ERROR, fmt, ap);
    va_end(ap);
    return status;
}

static void *allocate(const fmi2CallbackFunctions *cb, size_t n, size_t size)
{
    return cb->allocateMemory ? cb->allocateMemory(n, size) : calloc(n, size);
}

static void release(const fmi2CallbackFunctions *cb, void *p)
{
    if (p == NULL) return;
    if (cb->freeMemory) cb->freeMemory(p);
    else free(p);
}

/* 1 if the mode is in allowed_mask, else log why not and return 0. */
static int mode_allowed(const FmuBase *b, Mode mode, const char *function, unsigned allowed_mask)
{
    if (allowed_mask & IN(mode)) return 1;
    report(b, fmi2Error, "%s is not allowed in state '%s'", function, MODE_NAME[mode]);
    return 0;
}

/* Fill an FmuBase for fmi2Instantiate; returns 0 (after logging through `functions`) on bad arguments. */
static int base_init(FmuBase *b, fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                     const char *guid, const fmi2CallbackFunctions *functions, fmi2Boolean loggingOn)
{
    FmuBase tmp;
    size_t len;
    int k;

    memset(&tmp, 0, sizeof tmp);
    tmp.cb = *functions;
    tmp.instance_name = (char *)(instanceName ? instanceName : "?");
    if (instanceName == NULL || instanceName[0] == '\0') {
        report(&tmp, fmi2Error, "fmi2Instantiate: an instance name is required");
        return 0;
    }
    if (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation) {
        report(&tmp, fmi2Error, "fmi2Instantiate: unknown fmuType %d", (int)fmuType);
        return 0;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, guid) != 0) {
        report(&tmp, fmi2Error, "fmi2Instantiate: GUID mismatch: the host passed '%s', the binary is '%s' "
               "(modelDescription.xml and binary from different builds?)", fmuGUID ? fmuGUID : "(null)", guid);
        return 0;
    }
    len = strlen(instanceName);
    b->cb = *functions;
    b->instance_name = (char *)allocate(functions, len + 1, 1);
    if (b->instance_name == NULL) {
        report(&tmp, fmi2Error, "fmi2Instantiate: out of memory");
        return 0;
    }
    memcpy(b->instance_name, instanceName, len + 1);
    b->type = fmuType;
    b->logging_on = loggingOn ? 1 : 0;
    for (k = 0; k < NUM_LOG_CATEGORIES; k++) b->log_enabled[k] = 1;
    return 1;
}

static fmi2Status base_set_debug_logging(FmuBase *b, fmi2Boolean loggingOn, size_t nCategories,
                                         const fmi2String categories[])
{
    size_t i;
    int k;
    b->logging_on = loggingOn ? 1 : 0;
    if (nCategories == 0) {
        for (k = 0; k < NUM_LOG_CATEGORIES; k++) b->log_enabled[k] = loggingOn ? 1 : 0;
        return fmi2OK;
    }
    for (i = 0; i < nCategories; i++) {
        int found = 0;
        for (k = 0; k < NUM_LOG_CATEGORIES; k++) {
            if (categories[i] != NULL && strcmp(categories[i], LOG_CATEGORY[k]) == 0) {
                b->log_enabled[k] = loggingOn ? 1 : 0;
                found = 1;
            }
        }
        if (!found)
            return report(b, fmi2Error, "fmi2SetDebugLogging: unknown log category '%s' (known: logAll, "
                          "logStatusWarning, logStatusError)", categories[i] ? categories[i] : "(null)");
    }
    return fmi2OK;
}

/* Serialized FMU state: 8-byte tag, the payload size as 8 bytes, then the payload (a plain-data struct). */
#define STATE_TAG_SIZE 8
#define STATE_HEADER_SIZE (STATE_TAG_SIZE + 8)

static size_t serialized_size(size_t payload) { return STATE_HEADER_SIZE + payload; }

static void serialize_payload(const char tag[STATE_TAG_SIZE], const void *payload, size_t size, fmi2Byte *out)
{
    unsigned long long n = (unsigned long long)size;
    memcpy(out, tag, STATE_TAG_SIZE);
    memcpy(out + STATE_TAG_SIZE, &n, 8);
    memcpy(out + STATE_HEADER_SIZE, payload, size);
}

/* 1 if `data` is a serialized state of this FMU (tag and size match), else 0. */
static int payload_matches(const char tag[STATE_TAG_SIZE], const fmi2Byte *data, size_t n, size_t size)
{
    unsigned long long stored;
    if (data == NULL || n != serialized_size(size)) return 0;
    if (memcmp(data, tag, STATE_TAG_SIZE) != 0) return 0;
    memcpy(&stored, data + STATE_TAG_SIZE, 8);
    return stored == (unsigned long long)size;
}

#endif
