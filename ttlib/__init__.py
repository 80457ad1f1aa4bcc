"""ttlib: the reference implementation behind the This&That course notebooks."""
__version__ = "0.1.0"
