"""ttlib.vdm"""
