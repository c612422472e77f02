"""pythonfmu slave classes, one module per FMU, on the shared framework in ``framework.py``.

These modules are not imported from the project: ``fmu_build.build`` copies them, together with the
``model`` package, into a package whose name is unique to the FMU and the project version (for example
``bscosim_plant_0_1_0``), so that several of our FMUs, or our FMU next to a host that has this project
installed, never import each other's copy in the one interpreter that pythonfmu shares per process.
Inside that package ``from .model...`` and ``from .framework...`` resolve to the bundled copies.
"""
