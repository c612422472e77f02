"""pythonfmu slave classes, one module per FMU, on a framework split by job: ``pythonfmu_fixes``
(workarounds of pythonfmu 0.7's binary), ``variables`` (the variable table and its checks),
``model_description`` (units and ModelStructure) and ``slave`` (life cycle, value access, FMU state).

The modules import in place (``python -c "import ballscrew_cosim.fmu_build.slaves.plant"``), and
``fmu_build.build`` bundles into each FMU the slave module and what it imports, transitively, under a
package whose name is unique to the FMU and the project version (for example ``bscosim_plant_0_1_0``)
with the same layout, so the relative imports resolve alike; several of our FMUs, or our FMU next to a
host that has this project installed, so never import each other's copy in the one interpreter that
pythonfmu shares per process.
"""
