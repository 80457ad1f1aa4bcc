"""ttlib.eval"""
