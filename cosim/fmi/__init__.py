"""The general FMI 2.0 Co-Simulation master for any FMUs: FMU files, ports, the step grid, the
feedthrough graph, saved states, time-table inputs, the master (fixed and accuracy-controlled stepping),
simulate_system and the SSP reader."""
