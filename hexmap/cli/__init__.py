"""The hexmap command line (installed as ``hexmap.cli``)."""
