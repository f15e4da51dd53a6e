/* core_run on the MPS2 AN500 (qemu-system-arm -M mps2-an500): code and constants in ZBT SSRAM1
 * (4 MB at 0), data, bss (the core's workspace) and the stack in ZBT SSRAM2&3 (4 MB at 0x20000000);
 * frames go to the 16 MB PSRAM at 0x60000000 (mps2_an500.c). */
MEMORY
{
    SSRAM1  (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
    SSRAM23 (rw)  : ORIGIN = 0x20000000, LENGTH = 4M
}
ENTRY(reset_handler)
STACK_SIZE = 64K;
SECTIONS
{
    .text : {
        KEEP(*(.vectors))
        *(.text*)
        *(.rodata*)
        . = ALIGN(4);
    } > SSRAM1
    .ARM.exidx : { *(.ARM.exidx*) } > SSRAM1
    __data_load = LOADADDR(.data);
    .data : {
        __data_start = .;
        *(.data*)
        . = ALIGN(4);
        __data_end = .;
    } > SSRAM23 AT > SSRAM1
    .bss (NOLOAD) : {
        __bss_start = .;
        *(.bss*)
        *(COMMON)
        . = ALIGN(4);
        __bss_end = .;
    } > SSRAM23
    .stack (NOLOAD) : {
        . = ALIGN(8);
        __stack_bottom = .;
        . += STACK_SIZE;
        __stack_top = .;
    } > SSRAM23
}
