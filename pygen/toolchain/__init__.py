"""Toolchain: the one source of compiler flags and targets, the compilers, and the
firmware build.

=================  ===================================================================
``targets``        target names, every compiler and linker flag, ``target.json`` boards
``compiler``       finding arm-none-eabi-gcc, its binutils and the host compiler;
                   running a tool with a one-line error
``compile``        the one ARM compile and the one host compile
``link``           the one ARM link, objcopy
``measure``        image sizes, the one ``.su`` (stack usage) reader
``cache``          the one compile cache (cffi modules keyed by content hash)
``firmware``       the firmware image: sources, tick timer, link, measurements
``build``          ``pygen build``'s work: design or load, emit C, host object, firmware
                   images, the manifest, staged and moved into place
=================  ===================================================================

Imports :mod:`pygen.core`; ``build`` also the design and codegen layers below it.
"""
