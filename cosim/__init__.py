"""Co-simulation of the IWIP and adaptive IDA-PBC FMUs with an fmpy-based master."""
