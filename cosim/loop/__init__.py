"""The ball-screw closed loop on top of the FMI layer: the scenario and its metrics, the FMI-free reference loop,
the plant-only run, plots and the manifest check of the built FMUs."""
