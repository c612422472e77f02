"""Co-simulation master on fmpy: FMU loading, the master loop, scenarios, results and the command line."""
