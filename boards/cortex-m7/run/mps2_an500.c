/*
 * core_run's platform on the Arm MPS2 board with the AN500 FPGA image
 * (Cortex-M7), as qemu-system-arm -M mps2-an500 emulates it, bare metal:
 *   - start-up: the vector table, .data copied and .bss cleared (mps2_an500.ld);
 *   - memory: code in ZBT SSRAM1, data, the workspace and the stack in ZBT SSRAM2&3
 *     (mps2_an500.ld), frames in the 16 MB PSRAM;
 *   - files, output, command line and exit: Arm semihosting (BKPT 0xAB), which
 *     qemu serves from the host with -semihosting-config enable=on,target=native;
 *   - instructions: the CMSDK APB dual timer's 32-bit down-counter at the
 *     board's 25 MHz SYSCLK; under qemu's -icount shift=0 each instruction is
 *     1 ns of virtual time, so a tick is 40 instructions (checked against a
 *     loop of known length by tools/core_mcu_run.sh);
 *   - the stack's high-water mark: the free stack painted with a pattern and
 *     scanned for the deepest word written.
 */
#include <string.h>

#include "core_run_plat.h"

int core_run_main(void);

/* ---- start-up ------------------------------------------------------------------ */
extern uint32_t __data_load[], __data_start[], __data_end[], __bss_start[], __bss_end[];
extern uint32_t __stack_bottom[], __stack_top[];

void reset_handler(void);
static void fault_handler(void);

__attribute__((section(".vectors"), used)) static void (*const g_vectors[16])(void) = {
    (void (*)(void))(uintptr_t)__stack_top,
    reset_handler,
    fault_handler,
    fault_handler,
    fault_handler,
    fault_handler,
    fault_handler,
    0,
    0,
    0,
    0,
    fault_handler,
    fault_handler,
    0,
    fault_handler,
    fault_handler};

void reset_handler(void)
{
    memcpy(__data_start, __data_load, (size_t)((uintptr_t)__data_end - (uintptr_t)__data_start));
    memset(__bss_start, 0, (size_t)((uintptr_t)__bss_end - (uintptr_t)__bss_start));
    plat_exit(core_run_main());
}

/* ---- semihosting ------------------------------------------------------------------ */
enum {
    SYS_OPEN = 0x01,
    SYS_CLOSE = 0x02,
    SYS_WRITE0 = 0x04,
    SYS_READ = 0x06,
    SYS_FLEN = 0x0C,
    SYS_GET_CMDLINE = 0x15,
    SYS_EXIT = 0x18
};
enum { ADP_STOPPED_APPLICATION_EXIT = 0x20026, ADP_STOPPED_RUNTIME_ERROR_UNKNOWN = 0x20023 };

static int32_t semihost(uint32_t op, const void *arg)
{
    register uint32_t r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return (int32_t)r0;
}

static void fault_handler(void)
{
    semihost(SYS_WRITE0, "error: a fault (hard fault or an unhandled exception) on the Cortex-M7\n");
    plat_exit(3);
}

void plat_exit(int code)
{
    /* AArch32 SYS_EXIT takes the reason alone: qemu exits 0 for ApplicationExit, 1 otherwise */
    for (;;)
        semihost(SYS_EXIT, (const void *)(uintptr_t)(code == 0 ? ADP_STOPPED_APPLICATION_EXIT
                                                               : ADP_STOPPED_RUNTIME_ERROR_UNKNOWN));
}

void plat_write(const char *s)
{
    semihost(SYS_WRITE0, s);
}

int plat_cmdline(char *buf, size_t cap)
{
    uint32_t blk[2] = {(uint32_t)(uintptr_t)buf, (uint32_t)cap};
    char *s;
    if (semihost(SYS_GET_CMDLINE, blk) != 0) return -1;
    /* drop the program's own name */
    buf[cap - 1] = 0;
    s = buf;
    while (*s && *s != ' ') s++;
    while (*s == ' ') s++;
    memmove(buf, s, strlen(s) + 1);
    return 0;
}

long plat_read_file(const char *path, uint8_t *buf, size_t cap)
{
    uint32_t open_blk[3] = {(uint32_t)(uintptr_t)path, 1 /* "rb" */, (uint32_t)strlen(path)};
    int32_t h = semihost(SYS_OPEN, open_blk);
    int32_t len;
    size_t done = 0;
    if (h < 0) return -1;
    len = semihost(SYS_FLEN, &h);
    if (len < 0 || (size_t)len > cap) {
        semihost(SYS_CLOSE, &h);
        return len < 0 ? -1 : -2;
    }
    while (done < (size_t)len) { /* in 1 MB reads: each is one buffer on the host */
        size_t k = (size_t)len - done < (1u << 20) ? (size_t)len - done : (1u << 20);
        uint32_t rd_blk[3] = {(uint32_t)h, (uint32_t)(uintptr_t)(buf + done), (uint32_t)k};
        if (semihost(SYS_READ, rd_blk) != 0) break; /* bytes not read */
        done += k;
    }
    semihost(SYS_CLOSE, &h);
    return done == (size_t)len ? (long)len : -1;
}

/* ---- the frame buffer: the AN500's 16 MB PSRAM at 0x60000000 (not 0x21000000 as on the AN385) ---- */
#define PSRAM_BASE 0x60000000u
#define PSRAM_SIZE (16u << 20)
uint8_t *plat_frame_buf(size_t *cap)
{
    *cap = PSRAM_SIZE;
    return (uint8_t *)(uintptr_t)PSRAM_BASE;
}

/* ---- instructions: CMSDK APB dual timer 1 at 0x40002000 ------------------------- */
#define DT1_LOAD (*(volatile uint32_t *)0x40002000u)
#define DT1_VALUE (*(volatile uint32_t *)0x40002004u)
#define DT1_CTRL (*(volatile uint32_t *)0x40002008u)
#define INSNS_PER_TICK 40u /* 1 ns an instruction (-icount shift=0) at 25 MHz */
static uint32_t tick0(void)
{
    return DT1_VALUE;
}

void plat_count_start(void)
{
    DT1_CTRL = 0;
    DT1_LOAD = 0xFFFFFFFFu;
    DT1_CTRL = 0x82u; /* enabled, 32-bit, free-running, no prescale, no interrupt */
}

uint64_t plat_count_stop(void)
{
    uint32_t t = tick0();
    return (uint64_t)(0xFFFFFFFFu - t) * INSNS_PER_TICK;
}

uint64_t plat_count_loop(uint32_t n)
{
    plat_count_start();
    __asm__ volatile("1: subs %0, %0, #1\n\tbne 1b" : "+r"(n) : : "cc");
    return plat_count_stop();
}

/* ---- the stack's high-water mark -------------------------------------------------- */
#define PAINT 0x5AC3A53Cu
static uintptr_t
    g_ref; /* plat_stack_paint's stack pointer: where the next call's frame starts, near enough */
static uintptr_t g_paint_end;

void plat_stack_paint(void)
{
    uintptr_t p;
    __asm__ volatile("mov %0, sp" : "=r"(g_ref));
    /* paint up to 64 B below it: this function's own registers stay live */
    g_paint_end = (g_ref - 64u) & ~(uintptr_t)3;
    for (p = (uintptr_t)__stack_bottom; p < g_paint_end; p += 4) *(volatile uint32_t *)p = PAINT;
}

uint32_t plat_stack_used(void)
{
    uintptr_t p = (uintptr_t)__stack_bottom;
    while (p < g_paint_end && *(const volatile uint32_t *)p == PAINT) p += 4;
    if (p == (uintptr_t)__stack_bottom)
        return 0xFFFFFFFFu; /* the whole painted stack was written: overflowed */
    return (uint32_t)(g_ref - p);
}
