/*
 * Emulated NOR flash for the sim board and the tests (littlefs emubd
 * style): erase sets 0xFF, program can only clear bits, and a power cut can
 * be scheduled after N write operations (program units or erase blocks).
 * The operation at the cut is torn: half of it lands, then every later
 * operation fails with BC_ERR_IO until sim_flash_power_on().
 */
#ifndef BALLCAL_SIM_FLASH_H
#define BALLCAL_SIM_FLASH_H

#include <stdint.h>

#include "hal.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct sim_flash {
    uint8_t *mem;
    uint32_t size, erase_size, prog_size;
    int64_t budget; /* write operations before the cut; < 0 = no cut */
    int powered;
    uint64_t writes;   /* write operations performed */
    const char *path;  /* backing file (NULL = RAM only) */
    int fd;            /* its descriptor, or -1 */
    uint64_t dev, ino; /* the backing file's identity when opened */
    int lost;          /* the file changed under the board: every later operation fails */
} sim_flash;

extern const bc_flash_ops sim_flash_ops;

/* mem must hold size bytes; it is left as it is (a new chip: fill 0xFF). */
void sim_flash_init(sim_flash *s, uint8_t *mem, uint32_t size, uint32_t erase_size, uint32_t prog_size);
void sim_flash_power_on(sim_flash *s);
/* A chip backed by a file (`ballcal-fw --flash FILE`): every program and
 * erase is written through to the file at once (pwrite) and sync() is
 * fsync(), so killing the process at any moment is a power cut at that
 * point. A missing or empty file is a new, erased chip (*created = 1); a file
 * of another size is refused with BC_ERR_FORMAT and left untouched.
 * Reads come from the file, so a read-back verifies the medium. Before every
 * operation the file is checked to be the one opened, at its size: a file
 * truncated, replaced or removed under the running board fails that
 * operation and every later one with BC_ERR_IO (s->lost set; the board logs
 * it), and nothing more is written to it. */
int sim_flash_open_file(sim_flash *s, uint8_t *mem, const char *path, uint32_t size, uint32_t erase_size,
                        uint32_t prog_size, int *created);
void sim_flash_close(sim_flash *s);
bc_flash sim_flash_dev(sim_flash *s);

#ifdef __cplusplus
}
#endif

#endif
