/*
 * The simulated crane: the plant with friction (crane/plant.py) integrated by a port of
 * crane/integrate.py's advance, and quantising encoders as testbed/emulator.py's. Every sum and
 * product is written in the order of the Python, with the same constants and the same libm
 * functions, so that the results are Python's to the last bit (the Makefile's -ffp-contract=off
 * keeps the compiler from fusing them).
 */
#include "hardware.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#define PI 3.14159265358979323846 /* Python's math.pi */
#define TOLERANCE 1e-10           /* rtol = atol of the emulator */
#define MAX_SUBSTEPS 20000        /* fmu_plant/crane_plant.py */

const int hardware_is_simulated = 1;

const struct hardware_option hardware_options[] = {
    {"--x-resolution", "M", "cart encoder resolution [m] (default 1e-4)"},
    {"--theta-resolution", "DEG", "swing encoder resolution [deg] (default 0.1)"},
    {"--rates", NULL, "also measure and send the rates x_dot, theta_dot"},
    {"--set", "NAME=VALUE", "a plant parameter: M, m [kg], l [m], g [m/s^2], F_r0 [N], epsilon [m/s], "
                            "k_r [N s^2/m^2] (default crane/parameters.py TESTBED)"},
    {"--stop-file", "PATH", "the emergency stop switch: pressed while PATH exists"},
    {"--drive-timeout", "S", "the drive's own watchdog: zero force once it has run S seconds on a force not written "
                             "again (default 0.01)"},
    {NULL, NULL, NULL}};

/* crane/parameters.py TESTBED */
static double M = 6.5, m = 1.0, l = 0.75, g = 9.8, F_r0 = 4.4, epsilon = 0.01, k_r = -0.5;
static double x_resolution = 1e-4;                 /* [m] */
static double theta_resolution = 0.1 * (PI / 180.0); /* [rad], as math.radians(0.1) */
static int rates;
static const char *stop_file;
static double y[4]; /* x [m], x_dot [m/s], theta [rad], theta_dot [rad/s] */
static double force; /* [N], as last written */
static int failed;   /* an integration failed once, and was said */
/* The drive's own watchdog (hardware.h): a written force is held for the advance that follows the
 * write, whatever its length (a lockstep command's step), and then for at most drive_timeout [s]
 * of advances without a new write, after which the drive delivers zero force. */
static double drive_timeout = 0.01;
static double unrefreshed; /* [s] advanced on the force since the advance that followed its write */
static int fresh;          /* a force was written and no advance has run on it yet */
static unsigned long long drive_timeouts; /* advances run at zero force by the drive's watchdog */

/* Dormand & Prince (1980), as crane/integrate.py: each constant the same division of integers */
static const double A21 = 1.0 / 5.0;
static const double A31 = 3.0 / 40.0, A32 = 9.0 / 40.0;
static const double A41 = 44.0 / 45.0, A42 = -56.0 / 15.0, A43 = 32.0 / 9.0;
static const double A51 = 19372.0 / 6561.0, A52 = -25360.0 / 2187.0, A53 = 64448.0 / 6561.0, A54 = -212.0 / 729.0;
static const double A61 = 9017.0 / 3168.0, A62 = -355.0 / 33.0, A63 = 46732.0 / 5247.0, A64 = 49.0 / 176.0,
                    A65 = -5103.0 / 18656.0;
static const double B1 = 35.0 / 384.0, B3 = 500.0 / 1113.0, B4 = 125.0 / 192.0, B5 = -2187.0 / 6784.0,
                    B6 = 11.0 / 84.0;
static const double E1 = 71.0 / 57600.0, E3 = -71.0 / 16695.0, E4 = 71.0 / 1920.0, E5 = -17253.0 / 339200.0,
                    E6 = 22.0 / 525.0, E7 = -1.0 / 40.0;

/* crane.plant.state_derivative, with crane/friction.py and crane/dynamics.py inlined */
static void derivative(const double z[4], double F_a, double d[4]) {
    const double x_dot = z[1], theta = z[2], theta_dot = z[3];
    const double F = F_a - (F_r0 * tanh(x_dot / epsilon) - k_r * fabs(x_dot) * x_dot);
    const double s = sin(theta);
    const double c = cos(theta);
    const double x_ddot = (F + m * g * s * c + m * l * theta_dot * theta_dot * s) / (M + m * s * s);
    d[0] = x_dot;
    d[1] = x_ddot;
    d[2] = theta_dot;
    d[3] = -(c * x_ddot + g * s) / l;
}

/* crane.integrate.advance over an interval H [s] with F_a held: 0, or -1 (state unchanged) when
 * it failed; Python's min and max (the first argument unless the second is strictly smaller or
 * larger) spelled out, so that even their choices are the same */
static int advance(double state[4], double F_a, double H) {
    double t = 0.0, h = H, z[4], k1[4], k2[4], k3[4], k4[4], k5[4], k6[4], k7[4], y_new[4], err = 0.0, factor;
    double at[4];
    memcpy(at, state, sizeof at);
    derivative(at, F_a, k1);
    for (int substep = 0; substep < MAX_SUBSTEPS; substep++) {
        int finite = 1;
        if (H - t < h) h = H - t;
        for (int j = 0; j < 4; j++) z[j] = at[j] + h * (A21 * k1[j]);
        derivative(z, F_a, k2);
        for (int j = 0; j < 4; j++) z[j] = at[j] + h * (A31 * k1[j] + A32 * k2[j]);
        derivative(z, F_a, k3);
        for (int j = 0; j < 4; j++) z[j] = at[j] + h * (A41 * k1[j] + A42 * k2[j] + A43 * k3[j]);
        derivative(z, F_a, k4);
        for (int j = 0; j < 4; j++) z[j] = at[j] + h * (A51 * k1[j] + A52 * k2[j] + A53 * k3[j] + A54 * k4[j]);
        derivative(z, F_a, k5);
        for (int j = 0; j < 4; j++)
            z[j] = at[j] + h * (A61 * k1[j] + A62 * k2[j] + A63 * k3[j] + A64 * k4[j] + A65 * k5[j]);
        derivative(z, F_a, k6);
        for (int j = 0; j < 4; j++)
            y_new[j] = at[j] + h * (B1 * k1[j] + B3 * k3[j] + B4 * k4[j] + B5 * k5[j] + B6 * k6[j]);
        derivative(y_new, F_a, k7); /* first stage of the next sub-step (FSAL) */
        for (int j = 0; j < 4; j++) {
            const double scale_y = fabs(at[j]), scale_new = fabs(y_new[j]);
            const double e = fabs(h * (E1 * k1[j] + E3 * k3[j] + E4 * k4[j] + E5 * k5[j] + E6 * k6[j] + E7 * k7[j])) /
                             (TOLERANCE + TOLERANCE * (scale_new > scale_y ? scale_new : scale_y));
            if (j == 0 || e > err) err = e;
            finite &= isfinite(y_new[j]) && isfinite(k7[j]);
        }
        if (!(isfinite(err) && finite)) return -1;
        if (err <= 1.0) {
            t += h;
            memcpy(at, y_new, sizeof at);
            memcpy(k1, k7, sizeof k1);
            if (H - t <= 1e-12 * H) {
                memcpy(state, at, sizeof at);
                return 0;
            }
        }
        if (err == 0.0) {
            factor = 5.0;
        } else {
            const double proposed = 0.9 * pow(err, -0.2);
            const double floored = proposed > 0.2 ? proposed : 0.2;
            factor = floored < 5.0 ? floored : 5.0;
        }
        h *= factor;
    }
    return -1;
}

/* Python's round(v / resolution) * resolution: round half to even, and an int 0 that carries no
 * sign, hence + 0.0, which makes nearbyint's -0.0 the +0.0 Python gets */
static double quantise(double v, double resolution) { return (nearbyint(v / resolution) + 0.0) * resolution; }

/* a finite number, all of text; 0, or -1 */
static int number(const char *text, double *value) {
    char *end;
    if (!*text || strchr(" \t\n\v\f\r", *text)) return -1;
    *value = strtod(text, &end);
    return *end || !isfinite(*value) ? -1 : 0;
}

static int set_parameter(const char *text, char *error, size_t error_size) {
    static const struct {
        const char *name;
        double *value;
        int positive;
    } parameters[] = {{"M", &M, 1}, {"m", &m, 1}, {"l", &l, 1}, {"g", &g, 1},
                      {"F_r0", &F_r0, 0}, {"epsilon", &epsilon, 1}, {"k_r", &k_r, 0}};
    const char *equals = strchr(text, '=');
    double value;
    for (size_t i = 0; equals && i < sizeof parameters / sizeof parameters[0]; i++) {
        if (strlen(parameters[i].name) != (size_t)(equals - text) || strncmp(text, parameters[i].name, (size_t)(equals - text)))
            continue;
        if (number(equals + 1, &value) != 0 || (parameters[i].positive && !(value > 0.0))) {
            snprintf(error, error_size, "--set '%s': expected %s = a finite number%s", text, parameters[i].name,
                     parameters[i].positive ? " > 0" : "");
            return -1;
        }
        *parameters[i].value = value;
        return 0;
    }
    snprintf(error, error_size, "--set '%s': expected NAME=VALUE with NAME one of M, m, l, g, F_r0, epsilon, k_r", text);
    return -1;
}

int hardware_set_option(const char *name, const char *value, char *error, size_t error_size) {
    double v;
    if (strcmp(name, "--rates") == 0) {
        rates = 1;
        return 0;
    }
    if (strcmp(name, "--stop-file") == 0) {
        if (!*value) {
            snprintf(error, error_size, "--stop-file '': expected the path of a file");
            return -1;
        }
        stop_file = value;
        return 0;
    }
    if (strcmp(name, "--set") == 0) return set_parameter(value, error, error_size);
    if (strcmp(name, "--drive-timeout") == 0) {
        if (number(value, &v) != 0 || !(v > 0.0)) {
            snprintf(error, error_size, "--drive-timeout '%s': expected a time > 0 [s]", value);
            return -1;
        }
        drive_timeout = v;
        return 0;
    }
    if (strcmp(name, "--x-resolution") == 0 || strcmp(name, "--theta-resolution") == 0) {
        const int x = name[2] == 'x';
        if (number(value, &v) != 0 || !(v > 0.0)) {
            snprintf(error, error_size, "%s '%s': expected a resolution > 0 [%s]", name, value, x ? "m" : "deg");
            return -1;
        }
        if (x)
            x_resolution = v;
        else
            theta_resolution = v * (PI / 180.0); /* math.radians */
        return 0;
    }
    snprintf(error, error_size, "%s: not an option of the simulated crane", name);
    return -1;
}

int hardware_open(char *error, size_t error_size) {
    (void)error;
    (void)error_size;
    memset(y, 0, sizeof y); /* at rest, the load hanging straight down */
    force = 0.0;
    fresh = 0;
    unrefreshed = 0.0;
    return 0;
}

void hardware_close(void) {}

int hardware_read_encoders(double *x, double *theta, double *x_dot, double *theta_dot) {
    *x = quantise(y[0], x_resolution);
    *theta = quantise(y[2], theta_resolution);
    *x_dot = rates ? y[1] : 0.0;
    *theta_dot = rates ? y[3] : 0.0;
    return rates;
}

void hardware_write_force(double F_a) {
    force = F_a;
    fresh = 1;
    unrefreshed = 0.0;
}

int hardware_read_stop_switch(void) {
    struct stat status;
    return stop_file && stat(stop_file, &status) == 0;
}

void hardware_advance(double seconds) {
    double F = force;
    if (fresh) {
        fresh = 0;
    } else if ((unrefreshed += seconds) > drive_timeout * (1.0 + 1e-9) && F != 0.0) { /* beyond it, not by rounding */
        F = 0.0; /* not refreshed: the drive's own watchdog */
        drive_timeouts++;
    }
    if (advance(y, F, seconds) != 0 && !failed) {
        failed = 1; /* said once: the parameters, not a moment, are at fault */
        testbed_note("the simulated crane could not be integrated over %g s with F_a = %g N (%d sub-steps, rtol = "
                     "atol = %g); it stays where it was", seconds, F, MAX_SUBSTEPS, TOLERANCE);
    }
}

unsigned long long hardware_sim_drive_timeouts(void) { return drive_timeouts; }
