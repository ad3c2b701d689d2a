"""File and stream I/O: image sources, MCAP, tables, calibration files, configs."""
