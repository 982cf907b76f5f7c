"""Rerun recordings of runs, written headlessly to ``.rrd`` files."""
