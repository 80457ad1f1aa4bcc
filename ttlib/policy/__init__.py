"""ttlib.policy"""
