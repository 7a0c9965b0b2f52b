/*
 * iqv_runtime.h -- what the C translated from our Python (orchestrator/build/translate.py) calls besides
 * libm: Python's float and integer remainder and floor division (signs as in CPython), the shortest
 * round-trip decimal of a double (Python's repr, for messages), and the two ways translated code reports
 * trouble: iqv_raise (a Python exception: inst->raised, the message in inst->message) and iqv_fail_in
 * (IqvSlave.fail: latch the failure and log it with status error, under the slave's log category).
 *
 * Included by the generated model file after its ModelData type (which has the fields used here).
 */
#ifndef IQV_RUNTIME_H
#define IQV_RUNTIME_H

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* CPython's float_rem: fmod, then the sign of the divisor (a zero result takes the divisor's sign). */
static double iqv_pymod(double vx, double wx) __attribute__((unused));
static double iqv_pymod(double vx, double wx)
{
    double mod = fmod(vx, wx);
    if (mod != 0.0) {
        if ((wx < 0.0) != (mod < 0.0)) mod += wx;
    } else {
        mod = copysign(0.0, wx);
    }
    return mod;
}

static long long iqv_pyimod(long long a, long long b) __attribute__((unused));
static long long iqv_pyimod(long long a, long long b)
{
    long long m = a % b;
    if (m != 0 && ((m < 0) != (b < 0))) m += b;
    return m;
}

static long long iqv_pyfloordiv(long long a, long long b) __attribute__((unused));
static long long iqv_pyfloordiv(long long a, long long b)
{
    long long q = a / b;
    if ((a % b != 0) && ((a < 0) != (b < 0))) q -= 1;
    return q;
}

/* repr(x) of Python: the shortest decimal that reads back as x; exponent form below 1e-4 and from 1e16. */
static const char *iqv_repr(char buf[32], double x) __attribute__((unused));
static const char *iqv_repr(char buf[32], double x)
{
    char tmp[40], digits[24];
    int prec, exp10, nd, i, j;
    if (isnan(x)) return strcpy(buf, "nan");
    if (isinf(x)) return strcpy(buf, x > 0 ? "inf" : "-inf");
    if (x == 0.0) return strcpy(buf, signbit(x) ? "-0.0" : "0.0");
    for (prec = 1; prec <= 17; prec++) {
        snprintf(tmp, sizeof tmp, "%.*e", prec - 1, x);
        if (strtod(tmp, NULL) == x) break;
    }
    /* tmp = [-]d.ddde[+-]XX: collect the digits and the exponent */
    for (i = 0, nd = 0; tmp[i] != 'e'; i++)
        if (tmp[i] >= '0' && tmp[i] <= '9') digits[nd++] = tmp[i];
    exp10 = atoi(tmp + i + 1);
    while (nd > 1 && digits[nd - 1] == '0') nd--;
    digits[nd] = '\0';
    j = 0;
    if (x < 0) buf[j++] = '-';
    if (exp10 < -4 || exp10 >= 16) {
        buf[j++] = digits[0];
        if (nd > 1) {
            buf[j++] = '.';
            for (i = 1; i < nd; i++) buf[j++] = digits[i];
        }
        snprintf(buf + j, 32 - (size_t)j, "e%c%02d", exp10 < 0 ? '-' : '+', exp10 < 0 ? -exp10 : exp10);
        return buf;
    }
    if (exp10 < 0) {
        buf[j++] = '0';
        buf[j++] = '.';
        for (i = 0; i < -exp10 - 1; i++) buf[j++] = '0';
        for (i = 0; i < nd; i++) buf[j++] = digits[i];
    } else {
        for (i = 0; i <= exp10; i++) buf[j++] = i < nd ? digits[i] : '0';
        buf[j++] = '.';
        if (nd > exp10 + 1) {
            for (i = exp10 + 1; i < nd; i++) buf[j++] = digits[i];
        } else {
            buf[j++] = '0';
        }
    }
    buf[j] = '\0';
    return buf;
}

/* A Python exception in translated code: remembered until the caller (a try, or the FMI glue) handles it. */
static void iqv_raise(ModelData *inst, const char *exc_name, const char *fmt, ...) __attribute__((format(printf, 3, 4), unused));
static void iqv_raise(ModelData *inst, const char *exc_name, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(inst->message, sizeof inst->message, fmt, ap);
    va_end(ap);
    snprintf(inst->exc_name, sizeof inst->exc_name, "%s", exc_name);
    inst->raised = 1;
}

/* IqvSlave.fail(message, category): latch the first failure, log "<class>: <message>" with status error under
 * the FMI log category `category` (NULL: logStatusError), as the glue's model_log_error does. */
static void iqv_fail_in(ModelData *inst, const char *category, const char *fmt, ...)
    __attribute__((format(printf, 3, 4), unused));
static void iqv_fail_in(ModelData *inst, const char *category, const char *fmt, ...)
{
    char msg[sizeof inst->failure];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    if (inst->failure[0] == '\0') memcpy(inst->failure, msg, sizeof msg);
    model_log_error(inst, category, msg);
}

/* IqvSlave.fail(message): under logStatusError */
#define iqv_fail(inst, ...) iqv_fail_in((inst), NULL, __VA_ARGS__)

#endif
