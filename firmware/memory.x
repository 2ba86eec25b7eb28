/* QEMU's MPS2 AN386 / AN500 memory map: ZBT SSRAM1 (code, 4 MiB) at 0,
   SSRAM2/3 (data, 4 MiB) at 0x20000000, PSRAM (16 MiB) at 0x60000000. The
   recorded session lives in PSRAM (section .session), loaded with the
   image; on a real board it would be external flash. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
  PSRAM : ORIGIN = 0x60000000, LENGTH = 16M
}

SECTIONS
{
  .session : ALIGN(8)
  {
    KEEP(*(.session .session.*));
  } > PSRAM
}
INSERT AFTER .bss;
