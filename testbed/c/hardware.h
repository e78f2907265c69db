/*
 * The crane behind the testbed: what a rig owner fills in (make HARDWARE=my_rig.c) to put the
 * protocol in front of a real crane. hardware_sim.c is the simulated one.
 *
 * Threads. With the realtime clock, hardware_read_stop_switch, hardware_advance,
 * hardware_read_encoders and hardware_write_force are called from the control thread only, once
 * each per 1 kHz tick, in that order; the control thread's last call, when the program stops,
 * is hardware_write_force(0), before any other thread is stopped. With the lockstep clock
 * (simulated backend only), they are called from the network thread, per command, and from main
 * with 0 when the program stops, never at the same time. No two calls ever overlap.
 * hardware_open, hardware_set_option and hardware_close are called from main with no other
 * thread running; so is hardware_write_force, with 0, before the threads start and after they
 * stopped.
 *
 * The drive must have a watchdog of its own: a force that is not written again within a few
 * ticks must become zero by the drive itself, as most servo drives' command timeout does. The
 * program's watchdog zeroes the force when the bridge falls silent, but only while its control
 * thread runs; the drive's protects the cart when that thread cannot (a crash, a stalled
 * machine). The simulated drive has one (--drive-timeout).
 *
 * The tick's functions run in a 1 ms loop, possibly in SCHED_FIFO: they must return within a
 * small fraction of a millisecond, and must not block (no waiting on a device, a lock or the
 * network beyond the register access itself), allocate memory, or write to a terminal or file.
 * Whatever they need, hardware_open prepares. What they have to say, they pass to testbed_note.
 */
#ifndef TESTBED_HARDWARE_H
#define TESTBED_HARDWARE_H

#include <stddef.h>

/* 1 in the simulated backend, 0 in a real one: the lockstep clock, which moves the crane only
 * when a command says so, is refused with a real crane, which moves by itself. */
extern const int hardware_is_simulated;

/* The backend's command-line options, after the program's own: name ("--device"), the name of its
 * value in the help ("PATH"; NULL for a flag), help text. The last entry has a NULL name. */
struct hardware_option {
    const char *name;
    const char *value;
    const char *help;
};
extern const struct hardware_option hardware_options[];

/* One of hardware_options on the command line, in order, before hardware_open; value NULL for a
 * flag. 0, or -1 with a message naming the option, its value and what is expected into error
 * (the program then exits with status 2). */
int hardware_set_option(const char *name, const char *value, char *error, size_t error_size);

/* Open the hardware, the drive at zero force: 0, or -1 with the reason into error (exit status 1). */
int hardware_open(char *error, size_t error_size);

/* Close it; the drive was set to zero force just before. */
void hardware_close(void);

/* The encoders: x [m] the cart's position, theta [rad] the swing angle (0 hanging down), and,
 * where the rig measures them, x_dot [m/s] and theta_dot [rad/s]. Returns 1 when the rates are
 * measured, 0 when not (then set them to 0). */
int hardware_read_encoders(double *x, double *theta, double *x_dot, double *theta_dot);

/* Command the drive: F_a [N] on the cart, within +-force_limit, until the next call or until the
 * drive's own watchdog zeroes it (above). */
void hardware_write_force(double F_a);

/* The emergency stop switch: 1 while pressed, 0 when not. The program then commands 0 N, but a
 * real rig's stop circuit must cut the drive by itself: this is a report, not the safety function. */
int hardware_read_stop_switch(void);

/* Let the crane move for seconds [s] under the force last written. The simulated backend
 * integrates the crane here; a real backend leaves it empty, its crane moves by itself. */
void hardware_advance(double seconds);

/* Provided by the program, for the backend: a message (printf's format) that the main thread
 * writes to stderr later. It never blocks, and may be called from any function here; a message
 * that finds the program's queue full is dropped and counted. */
void testbed_note(const char *format, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 1, 2)))
#endif
    ;

#endif
