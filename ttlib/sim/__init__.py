"""ttlib.sim"""
