"""ttlib.widgets"""
