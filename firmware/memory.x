/* QEMU's MPS2 AN386 / AN500 memory map: ZBT SSRAM1 (code, 4 MiB) at 0,
   SSRAM2/3 (data, 4 MiB) at 0x20000000. The recorded session is read-only
   data in FLASH, beside the code (up to about 3.5 MiB of session). */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
