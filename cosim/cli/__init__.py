"""The command line: one module per command (``build``, ``ssp``, ``plant``, ``run``, ``sweep``,
``paper``, ``bench``, ``simulate``, ``interop``), the parser entry :mod:`.main`, the option types
:mod:`.argtypes` and the options several commands share, :mod:`.common`."""
