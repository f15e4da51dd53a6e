/*
 * core_run's platform: what the harness needs from the machine it runs on.
 * Two implementations: mps2_an500.c (bare metal on the MPS2 AN500's
 * Cortex-M7, as qemu-system-arm -M mps2-an500 emulates it: semihosting for
 * files and output, the CMSDK dual timer for instructions) and host.c (x86,
 * stdio; nothing measured). The harness's output lines are identical on both
 * but for the measurements, which host.c reports as 0.
 */
#ifndef BALLCAL_CORE_RUN_PLAT_H
#define BALLCAL_CORE_RUN_PLAT_H

#include <stddef.h>
#include <stdint.h>

/* The command line after the program's name, as one NUL-terminated string
 * (arguments separated by single spaces). Returns 0, or -1 when it does not
 * fit in cap bytes. */
int plat_cmdline(char *buf, size_t cap);
/* Reads the whole file at path into buf (at most cap bytes). Returns its size,
 * -1 when it cannot be opened, -2 when it is larger than cap. */
long plat_read_file(const char *path, uint8_t *buf, size_t cap);
/* Writes a NUL-terminated string to the output. */
void plat_write(const char *s);
/* Starts counting instructions; plat_count_stop returns how many ran since
 * (0 where nothing is counted). */
void plat_count_start(void);
uint64_t plat_count_stop(void);
/* Counts a loop of n iterations of two instructions (subs, bne): the count's
 * check. Returns what plat_count_stop gave (0 where nothing is counted). */
uint64_t plat_count_loop(uint32_t n);
/* Paints the free stack below the caller's frame; plat_stack_used returns how
 * far below it (bytes) the stack was written since: the stack of a call made
 * from the same frame, to within a few words (0 where not measured,
 * 0xFFFFFFFF when the painted stack overflowed). */
void plat_stack_paint(void);
uint32_t plat_stack_used(void);
/* The buffer frames are read into, and its size. */
uint8_t *plat_frame_buf(size_t *cap);
/* Ends the program: 0 success, else failure. */
void plat_exit(int code);

#endif
