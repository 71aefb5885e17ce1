/* QEMU bare-metal harness image (host_sim.qemu_count): mps2-an385/an386 memory map. */
MEMORY { CODE (rx) : ORIGIN = 0x00000000, LENGTH = 4M  RAM (rwx) : ORIGIN = 0x20000000, LENGTH = 256K }
SECTIONS {
    .text : { KEEP(*(.vectors)) *(.text*) *(.rodata*) . = ALIGN(4); } > CODE
    .bss (NOLOAD) : { _sbss = .; *(.bss*) *(COMMON) *(.data*) . = ALIGN(4); _ebss = .; } > RAM
    /DISCARD/ : { *(.ARM.exidx*) *(.ARM.extab*) }
    _estack = ORIGIN(RAM) + LENGTH(RAM);
}
