"""Build the project's FMI 2.0 Co-Simulation FMUs with pythonfmu (``python -m ballscrew_cosim.fmu_build``)."""
